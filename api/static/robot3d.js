// The robot in 3D on a 2D canvas: a perspective projection with an orbiting camera.
// Table (outline and grid), motors as boxes on it, links from each motor centre
// (z = 0) to its platform joint, the platform as a triangle in its disk.

import { platformJoints } from "./geometry.js";
import { MOTOR_COLOURS } from "./plot.js";

const MOTOR_HEIGHT = 0.035;

function sub(a, b) { return [a[0] - b[0], a[1] - b[1], a[2] - b[2]]; }
function dot(a, b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }
function cross(a, b) { return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]; }
function norm(a) { const n = Math.hypot(a[0], a[1], a[2]) || 1; return [a[0] / n, a[1] / n, a[2] / n]; }

export class RobotView {
  /** canvas: the element; params: /v1/robot params; traj: the trajectory JSON. */
  constructor(canvas, params, traj) {
    this.canvas = canvas;
    this.ctx = canvas.getContext("2d");
    this.params = params;
    this.traj = traj;
    this.index = 0;
    this.resetCamera();
    this._bind();
    this.resize();
  }

  resetCamera() {
    this.azimuth = -Math.PI / 2 - 0.55;
    this.elevation = 0.5;
    this.distance = 1.05;
    this.target = [0, 0, 0.06];
  }

  _bind() {
    const c = this.canvas;
    let drag = null;
    c.addEventListener("pointerdown", (e) => {
      drag = { x: e.clientX, y: e.clientY, az: this.azimuth, el: this.elevation };
      c.setPointerCapture(e.pointerId);
    });
    c.addEventListener("pointermove", (e) => {
      if (!drag) return;
      this.azimuth = drag.az - (e.clientX - drag.x) * 0.01;
      this.elevation = Math.max(0.05, Math.min(1.55, drag.el + (e.clientY - drag.y) * 0.01));
      this.draw();
    });
    const end = () => { drag = null; };
    c.addEventListener("pointerup", end);
    c.addEventListener("pointercancel", end);
    c.addEventListener("wheel", (e) => {
      e.preventDefault();
      this.distance = Math.max(0.35, Math.min(3, this.distance * Math.exp(e.deltaY * 0.001)));
      this.draw();
    }, { passive: false });
    c.addEventListener("keydown", (e) => {
      const step = 0.08;
      const keys = {
        ArrowLeft: () => { this.azimuth += step; },
        ArrowRight: () => { this.azimuth -= step; },
        ArrowUp: () => { this.elevation = Math.min(1.55, this.elevation + step); },
        ArrowDown: () => { this.elevation = Math.max(0.05, this.elevation - step); },
        "+": () => { this.distance = Math.max(0.35, this.distance / 1.1); },
        "-": () => { this.distance = Math.min(3, this.distance * 1.1); },
      };
      if (keys[e.key]) {
        e.preventDefault();
        keys[e.key]();
        this.draw();
      }
    });
    if (typeof ResizeObserver !== "undefined") {
      this._observer = new ResizeObserver(() => this.resize());
      this._observer.observe(c);
    }
  }

  resize() {
    const ratio = window.devicePixelRatio || 1;
    const w = Math.max(200, Math.round(this.canvas.clientWidth * ratio));
    const h = Math.max(150, Math.round(this.canvas.clientHeight * ratio));
    if (this.canvas.width !== w || this.canvas.height !== h) {
      this.canvas.width = w;
      this.canvas.height = h;
    }
    this.draw();
  }

  setIndex(i) {
    this.index = i;
    this.draw();
  }

  _camera() {
    const ce = Math.cos(this.elevation);
    const eye = [
      this.target[0] + this.distance * ce * Math.cos(this.azimuth),
      this.target[1] + this.distance * ce * Math.sin(this.azimuth),
      this.target[2] + this.distance * Math.sin(this.elevation),
    ];
    const f = norm(sub(this.target, eye));
    const r = norm(cross(f, [0, 0, 1]));
    const u = cross(r, f);
    const focal = Math.min(this.canvas.width, this.canvas.height * 1.4) * 1.25;
    const cx = this.canvas.width / 2;
    const cy = this.canvas.height / 2;
    return (p) => {
      const v = sub(p, eye);
      const z = Math.max(1e-3, dot(v, f));
      return [cx + (focal * dot(v, r)) / z, cy - (focal * dot(v, u)) / z, z];
    };
  }

  draw() {
    const { ctx, canvas, params, traj } = this;
    if (!traj || !traj.times.length) return;
    const P = this._camera();
    const ratio = window.devicePixelRatio || 1;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#f4f6f8";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    ctx.lineJoin = "round";
    ctx.lineCap = "round";

    const poly = (pts, fill, stroke, width = 1) => {
      ctx.beginPath();
      pts.forEach((p, i) => {
        const [x, y] = P(p);
        if (i) ctx.lineTo(x, y);
        else ctx.moveTo(x, y);
      });
      ctx.closePath();
      if (fill) { ctx.fillStyle = fill; ctx.fill(); }
      if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = width * ratio; ctx.stroke(); }
    };
    const line = (pts, stroke, width = 1) => {
      ctx.beginPath();
      pts.forEach((p, i) => {
        const [x, y] = P(p);
        if (i) ctx.lineTo(x, y);
        else ctx.moveTo(x, y);
      });
      ctx.strokeStyle = stroke;
      ctx.lineWidth = width * ratio;
      ctx.stroke();
    };

    // The table with a 0.1 m grid.
    const [tx, ty] = params.table_size;
    poly([[-tx / 2, -ty / 2, 0], [tx / 2, -ty / 2, 0], [tx / 2, ty / 2, 0], [-tx / 2, ty / 2, 0]], "#dfe4ea", "#495057", 1.5);
    for (let x = -0.4; x <= 0.4 + 1e-9; x += 0.1) line([[x, -ty / 2, 0], [x, ty / 2, 0]], "#c5ccd4", 0.7);
    for (let y = -0.3; y <= 0.3 + 1e-9; y += 0.1) line([[-tx / 2, y, 0], [tx / 2, y, 0]], "#c5ccd4", 0.7);
    line([[0, 0, 0], [0.1, 0, 0]], "#c92a2a", 2);
    line([[0, 0, 0], [0, 0.1, 0]], "#2b8a3e", 2);
    line([[0, 0, 0], [0, 0, 0.1]], "#1f6fb4", 2);

    // The motors' whole paths on the table and the platform centre's path.
    for (let m = 0; m < 3; m++) line(traj.motors.map((s) => [s[m][0], s[m][1], 0.0005]), MOTOR_COLOURS[m], 1.2);
    line(traj.positions, "#868e96", 1);

    const i = Math.min(this.index, traj.times.length - 1);
    const motors = traj.motors[i];
    const position = traj.positions[i];
    const joints = platformJoints(position, traj.quaternions[i], params);

    // Motor boxes: faces sorted far to near.
    const [fx, fy] = params.motor_footprint;
    const faces = [];
    motors.forEach(([x, y], m) => {
      const c = [
        [x - fx / 2, y - fy / 2], [x + fx / 2, y - fy / 2], [x + fx / 2, y + fy / 2], [x - fx / 2, y + fy / 2],
      ];
      const bottom = c.map(([a, b]) => [a, b, 0]);
      const top = c.map(([a, b]) => [a, b, MOTOR_HEIGHT]);
      for (let k = 0; k < 4; k++) {
        const n = (k + 1) % 4;
        faces.push({ pts: [bottom[k], bottom[n], top[n], top[k]], shade: 0.75 + 0.06 * k, m });
      }
      faces.push({ pts: top, shade: 1, m });
    });
    for (const f of faces) f.depth = f.pts.reduce((s, p) => s + P(p)[2], 0) / f.pts.length;
    faces.sort((a, b) => b.depth - a.depth);
    for (const f of faces) {
      ctx.globalAlpha = 0.9;
      poly(f.pts, shade(MOTOR_COLOURS[f.m], f.shade), "#212529", 0.8);
      ctx.globalAlpha = 1;
    }

    // Links, then the platform (disk outline and the triangle of its joints).
    motors.forEach(([x, y], m) => line([[x, y, 0], joints[m]], "#343a40", 3.2));
    motors.forEach(([x, y], m) => line([[x, y, 0], joints[m]], MOTOR_COLOURS[m], 1.4));
    const disk = [];
    const R = params.platform_radius;
    const jx = sub(joints[0], position);
    const jy = sub(joints[1], position);
    // The disk in the platform plane, spanned by two joint directions.
    const e1 = norm(jx);
    const e2 = norm(sub(jy, e1.map((v) => v * dot(jy, e1))));
    for (let k = 0; k < 40; k++) {
      const t = (2 * Math.PI * k) / 40;
      disk.push([0, 1, 2].map((d) => position[d] + R * (Math.cos(t) * e1[d] + Math.sin(t) * e2[d])));
    }
    poly(disk, "rgba(250, 176, 5, 0.35)", "#e67700", 1.2);
    poly(joints, "rgba(250, 176, 5, 0.85)", "#7f4f00", 1.5);
    for (const j of joints) {
      const [x, y] = P(j);
      ctx.beginPath();
      ctx.arc(x, y, 3 * ratio, 0, 2 * Math.PI);
      ctx.fillStyle = "#212529";
      ctx.fill();
    }

    ctx.fillStyle = "#212529";
    ctx.font = `${12 * ratio}px system-ui, sans-serif`;
    ctx.fillText(`t = ${traj.times[i].toFixed(3)} s`, 10 * ratio, 18 * ratio);
  }
}

function shade(hex, k) {
  const n = parseInt(hex.slice(1), 16);
  const c = [(n >> 16) & 255, (n >> 8) & 255, n & 255].map((v) => Math.round(Math.min(255, v * k + 40 * (1 - k) + 30)));
  return `rgb(${c[0]}, ${c[1]}, ${c[2]})`;
}

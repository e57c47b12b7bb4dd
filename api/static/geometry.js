// Poses and robot geometry: quaternions (scalar last, as the API), roll/pitch/yaw, joints.

/** Rotation matrix (rows) of a unit quaternion [x, y, z, w]. */
export function rotation([x, y, z, w]) {
  const n = Math.hypot(x, y, z, w) || 1;
  x /= n; y /= n; z /= n; w /= n;
  return [
    [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
  ];
}

/** Roll, pitch, yaw in degrees with R = Rz(yaw) Ry(pitch) Rx(roll) (the API's rpy_deg). */
export function rpyDeg(q) {
  const R = rotation(q);
  const deg = 180 / Math.PI;
  const pitch = Math.asin(Math.max(-1, Math.min(1, -R[2][0])));
  return [Math.atan2(R[2][1], R[2][2]) * deg, pitch * deg, Math.atan2(R[1][0], R[0][0]) * deg];
}

export function apply(R, v) {
  return [
    R[0][0] * v[0] + R[0][1] * v[1] + R[0][2] * v[2],
    R[1][0] * v[0] + R[1][1] * v[1] + R[1][2] * v[2],
    R[2][0] * v[0] + R[2][1] * v[1] + R[2][2] * v[2],
  ];
}

/** The platform joints in the table frame: position + R (r cos a, r sin a, 0). */
export function platformJoints(position, quaternion, params) {
  const R = rotation(quaternion);
  const r = params.platform_radius;
  return params.joint_angles.map((a) => {
    const v = apply(R, [r * Math.cos(a), r * Math.sin(a), 0]);
    return [position[0] + v[0], position[1] + v[1], position[2] + v[2]];
  });
}

/** Index of the sample at or just before time t (times ascending). */
export function sampleAt(times, t) {
  let lo = 0;
  let hi = times.length - 1;
  if (t <= times[0]) return 0;
  if (t >= times[hi]) return hi;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (times[mid] <= t) lo = mid;
    else hi = mid;
  }
  return lo;
}

/** A sampling rate giving about `samples` samples over `duration` seconds (Hz, bounded). */
export function rateFor(duration, samples = 600) {
  if (!(duration > 0)) return 1000;
  return Math.round(Math.min(5000, Math.max(20, samples / duration)));
}

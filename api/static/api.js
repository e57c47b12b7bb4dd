// The JSON API from the browser: the token, fetch with a time limit, problem details.

const TOKEN_KEY = "planar-robot.token";

/** Take `#token=...` from the URL into sessionStorage and drop it from the address bar. */
export function takeTokenFromHash() {
  const match = /(?:^#|&)token=([^&]*)/.exec(location.hash);
  if (!match) return false;
  setToken(decodeURIComponent(match[1]));
  const rest = location.hash.slice(1).split("&").filter((p) => !p.startsWith("token="));
  history.replaceState(null, "", location.pathname + location.search + (rest.length ? "#" + rest.join("&") : ""));
  return true;
}

export function getToken() {
  return sessionStorage.getItem(TOKEN_KEY);
}

export function setToken(token) {
  sessionStorage.setItem(TOKEN_KEY, token.trim());
}

export function clearToken() {
  sessionStorage.removeItem(TOKEN_KEY);
}

/** An answer that is not 2xx, with its RFC 9457 problem (or a made-up one). */
export class ApiError extends Error {
  constructor(status, problem) {
    super(problem.detail || problem.title || `HTTP ${status}`);
    this.name = "ApiError";
    this.status = status;
    this.problem = problem;
  }
}

/**
 * Call the API. Resolves to the parsed JSON body (null for 204); rejects with
 * an ApiError carrying the problem details, also for network errors and time-outs.
 */
export async function api(path, { method = "GET", body, timeoutMs = 30000, headers = {} } = {}) {
  const token = getToken();
  const controller = new AbortController();
  const timer = setTimeout(() => controller.abort(), timeoutMs);
  const init = { method, headers: { Accept: "application/json", ...headers }, signal: controller.signal };
  if (token) init.headers.Authorization = `Bearer ${token}`;
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let response;
  try {
    response = await fetch(path, init);
  } catch (exc) {
    const timedOut = exc && exc.name === "AbortError";
    throw new ApiError(0, {
      title: timedOut ? "The request timed out" : "The service cannot be reached",
      detail: timedOut ? `no answer from ${path} within ${timeoutMs / 1000} s` : String(exc && exc.message),
      instance: path,
    });
  } finally {
    clearTimeout(timer);
  }
  if (response.status === 204) return null;
  const type = response.headers.get("content-type") || "";
  let data = null;
  if (type.includes("json")) {
    try {
      data = await response.json();
    } catch {
      data = null;
    }
  } else {
    data = await response.text();
  }
  if (!response.ok) {
    const problem =
      data && typeof data === "object"
        ? data
        : { title: response.statusText || `HTTP ${response.status}`, detail: typeof data === "string" ? data.slice(0, 500) : null };
    if (problem.status === undefined) problem.status = response.status;
    const retry = response.headers.get("retry-after");
    if (retry) problem.retry_after = retry;
    throw new ApiError(response.status, problem);
  }
  return data;
}

export const sleep = (ms) => new Promise((resolve) => setTimeout(resolve, ms));

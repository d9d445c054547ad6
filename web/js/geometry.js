// Plane geometry of the arena, in world millimetres: bounding boxes, obstacles (the planner's
// circle, rect and convex polygon shapes) and their clearance, path length and duration, and
// the view transform that fits a box into a canvas. Pure: no DOM.

/** Radius of an e-puck, mm (the planner's default `robot_radius`). */
export const ROBOT_RADIUS_MM = 37;

/** The box `{x0, y0, x1, y1}` around `points`, or null for none. */
export function bounds(points) {
  let box = null;
  for (const p of points) {
    if (!Number.isFinite(p.x) || !Number.isFinite(p.y)) continue;
    if (!box) box = { x0: p.x, y0: p.y, x1: p.x, y1: p.y };
    else box = { x0: Math.min(box.x0, p.x), y0: Math.min(box.y0, p.y), x1: Math.max(box.x1, p.x), y1: Math.max(box.y1, p.y) };
  }
  return box;
}

/** The corners of obstacle `o` (its box for a circle), for fitting the view. */
export function obstacleCorners(o) {
  if (o.circle) return [{ x: o.circle.x - o.circle.r, y: o.circle.y - o.circle.r }, { x: o.circle.x + o.circle.r, y: o.circle.y + o.circle.r }];
  if (o.rect) return [{ x: o.rect.x0, y: o.rect.y0 }, { x: o.rect.x1, y: o.rect.y1 }];
  return o.polygon.points;
}

/** Where an obstacle's number is written: its centre. */
export function obstacleCentre(o) {
  if (o.circle) return { x: o.circle.x, y: o.circle.y };
  if (o.rect) return { x: (o.rect.x0 + o.rect.x1) / 2, y: (o.rect.y0 + o.rect.y1) / 2 };
  const n = o.polygon.points.length;
  return o.polygon.points.reduce((c, p) => ({ x: c.x + p.x / n, y: c.y + p.y / n }), { x: 0, y: 0 });
}

/** Distance from `p` to the segment `a`–`b`. */
export function segmentDistance(p, a, b) {
  const dx = b.x - a.x, dy = b.y - a.y;
  const len2 = dx * dx + dy * dy;
  const t = len2 === 0 ? 0 : Math.max(0, Math.min(1, ((p.x - a.x) * dx + (p.y - a.y) * dy) / len2));
  return Math.hypot(p.x - (a.x + t * dx), p.y - (a.y + t * dy));
}

/** True if `p` lies inside convex polygon `points` (either winding). */
function insideConvex(points, p) {
  let sign = 0;
  for (let i = 0; i < points.length; i++) {
    const a = points[i], b = points[(i + 1) % points.length];
    const cross = (b.x - a.x) * (p.y - a.y) - (b.y - a.y) * (p.x - a.x);
    if (cross !== 0) {
      if (sign && Math.sign(cross) !== sign) return false;
      sign = Math.sign(cross);
    }
  }
  return true;
}

/** Distance from `p` to obstacle `o`: 0 inside it. */
export function obstacleDistance(o, p) {
  if (o.circle) return Math.max(0, Math.hypot(p.x - o.circle.x, p.y - o.circle.y) - o.circle.r);
  if (o.rect) {
    const dx = Math.max(o.rect.x0 - p.x, 0, p.x - o.rect.x1);
    const dy = Math.max(o.rect.y0 - p.y, 0, p.y - o.rect.y1);
    return Math.hypot(dx, dy);
  }
  const points = o.polygon.points;
  if (insideConvex(points, p)) return 0;
  return Math.min(...points.map((a, i) => segmentDistance(p, a, points[(i + 1) % points.length])));
}

/** Index of the topmost (last) obstacle within `pad` mm of `p`, or null. */
export function hitObstacle(obstacles, p, pad = 0) {
  for (let i = obstacles.length - 1; i >= 0; i--) if (obstacleDistance(obstacles[i], p) <= pad) return i;
  return null;
}

/** Length of the polyline through `points`, mm. */
export function pathLength(points) {
  let length = 0;
  for (let i = 1; i < points.length; i++) length += Math.hypot(points[i].x - points[i - 1].x, points[i].y - points[i - 1].y);
  return length;
}

/** Seconds a path takes at the reference velocity `vr` (mm/s); null without a positive one. */
export function estimatedDuration(points, vr) {
  return vr > 0 ? pathLength(points) / vr : null;
}

/** The scale (px per mm) and origin (screen px of world (0, 0), y up) that fit `box` into a
 * `width` × `height` canvas with `margin` px each side, showing at least `minSpan` mm each way. */
export function fitView(box, width, height, { margin = 40, minSpan = 200, maxScale = 50, minScale = 0.001 } = {}) {
  const b = box || { x0: 0, y0: 0, x1: 1000, y1: 800 };
  const spanX = Math.max(b.x1 - b.x0, minSpan), spanY = Math.max(b.y1 - b.y0, minSpan);
  const usableX = Math.max(1, width - 2 * margin), usableY = Math.max(1, height - 2 * margin);
  const scale = Math.min(maxScale, Math.max(minScale, Math.min(usableX / spanX, usableY / spanY)));
  const cx = (b.x0 + b.x1) / 2, cy = (b.y0 + b.y1) / 2;
  return { scale, originX: width / 2 - cx * scale, originY: height / 2 + cy * scale };
}

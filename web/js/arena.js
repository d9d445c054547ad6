// The arena view: world millimetres (y up) on a canvas, with grid, scale bar, pan, zoom and
// fit-to-content; draws the reference mission, the edited path, obstacles, a run overlay,
// the driven trail and the robot at its pose.

const ROBOT_RADIUS_MM = 37;

export class ArenaView {
  constructor(canvas) {
    this.canvas = canvas;
    this.ctx = canvas.getContext('2d');
    this.scale = 1; // px per mm
    this.originX = 0; // screen px of world x = 0
    this.originY = 0; // screen px of world y = 0
    this.fitted = false;
  }

  resize() {
    const rect = this.canvas.getBoundingClientRect();
    const ratio = window.devicePixelRatio || 1;
    this.canvas.width = Math.max(1, Math.round(rect.width * ratio));
    this.canvas.height = Math.max(1, Math.round(rect.height * ratio));
    this.ratio = ratio;
    this.width = rect.width;
    this.height = rect.height;
  }

  toScreen(p) {
    return { x: this.originX + p.x * this.scale, y: this.originY - p.y * this.scale };
  }

  toWorld(sx, sy) {
    return { x: (sx - this.originX) / this.scale, y: (this.originY - sy) / this.scale };
  }

  /** Zooms by `factor` around screen point (sx, sy). */
  zoomAt(sx, sy, factor) {
    const world = this.toWorld(sx, sy);
    this.scale = Math.min(50, Math.max(0.01, this.scale * factor));
    this.originX = sx - world.x * this.scale;
    this.originY = sy + world.y * this.scale;
  }

  pan(dx, dy) {
    this.originX += dx;
    this.originY += dy;
  }

  /** Fits the view to `points` (world mm) with a margin, showing at least 400 mm each way. */
  fit(points) {
    let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
    for (const p of points) { x0 = Math.min(x0, p.x); x1 = Math.max(x1, p.x); y0 = Math.min(y0, p.y); y1 = Math.max(y1, p.y); }
    if (!points.length) { x0 = 0; x1 = 1000; y0 = 0; y1 = 800; }
    const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
    const spanX = Math.max(x1 - x0, 400), spanY = Math.max(y1 - y0, 400);
    const margin = 60;
    this.scale = Math.min((this.width - 2 * margin) / spanX, (this.height - 2 * margin) / spanY);
    this.scale = Math.min(50, Math.max(0.01, this.scale));
    this.originX = this.width / 2 - cx * this.scale;
    this.originY = this.height / 2 + cy * this.scale;
    this.fitted = true;
  }

  /** Index of the waypoint of `points` within `px` pixels of screen point (sx, sy), or null. */
  hit(points, sx, sy, px = 8) {
    for (let i = points.length - 1; i >= 0; i--) {
      const s = this.toScreen(points[i]);
      if (Math.hypot(s.x - sx, s.y - sy) <= px) return i;
    }
    return null;
  }

  gridStep() {
    const targetPx = 80;
    const raw = targetPx / this.scale;
    const pow = 10 ** Math.floor(Math.log10(raw));
    return [1, 2, 5, 10].map((m) => m * pow).find((s) => s >= raw) || 10 * pow;
  }

  drawGrid(ctx) {
    const step = this.gridStep();
    const topLeft = this.toWorld(0, 0), bottomRight = this.toWorld(this.width, this.height);
    ctx.lineWidth = 1;
    ctx.font = '11px system-ui, sans-serif';
    ctx.fillStyle = '#9aa1ad';
    for (let x = Math.floor(topLeft.x / step) * step; x <= bottomRight.x; x += step) {
      const s = this.toScreen({ x, y: 0 });
      ctx.strokeStyle = x === 0 ? '#b9bfca' : '#eceef2';
      ctx.beginPath(); ctx.moveTo(s.x, 0); ctx.lineTo(s.x, this.height); ctx.stroke();
      ctx.fillText(`${+x.toFixed(3)}`, s.x + 2, this.height - 4);
    }
    for (let y = Math.floor(bottomRight.y / step) * step; y <= topLeft.y; y += step) {
      const s = this.toScreen({ x: 0, y });
      ctx.strokeStyle = y === 0 ? '#b9bfca' : '#eceef2';
      ctx.beginPath(); ctx.moveTo(0, s.y); ctx.lineTo(this.width, s.y); ctx.stroke();
      ctx.fillText(`${+y.toFixed(3)}`, 2, s.y - 2);
    }
    // Scale bar.
    const barPx = step * this.scale;
    const bx = this.width - barPx - 20, by = this.height - 20;
    ctx.strokeStyle = '#1f2430'; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(bx, by); ctx.lineTo(bx + barPx, by); ctx.moveTo(bx, by - 4); ctx.lineTo(bx, by + 4); ctx.moveTo(bx + barPx, by - 4); ctx.lineTo(bx + barPx, by + 4); ctx.stroke();
    ctx.fillStyle = '#1f2430';
    ctx.fillText(`${step} mm`, bx + barPx / 2 - 16, by - 6);
  }

  polyline(ctx, points, style, width, dash = []) {
    if (points.length < 2) return;
    ctx.strokeStyle = style; ctx.lineWidth = width; ctx.setLineDash(dash);
    ctx.beginPath();
    points.forEach((p, i) => { const s = this.toScreen(p); if (i) ctx.lineTo(s.x, s.y); else ctx.moveTo(s.x, s.y); });
    ctx.stroke();
    ctx.setLineDash([]);
  }

  waypoints(ctx, points, color, { numbered = false, selected = null, target = null } = {}) {
    ctx.font = '12px system-ui, sans-serif';
    points.forEach((p, i) => {
      const s = this.toScreen(p);
      ctx.fillStyle = i === target ? '#dc2626' : color;
      ctx.beginPath(); ctx.arc(s.x, s.y, i === selected ? 7 : 4.5, 0, 2 * Math.PI); ctx.fill();
      if (i === selected) { ctx.strokeStyle = '#111'; ctx.lineWidth = 2; ctx.stroke(); }
      if (numbered) { ctx.fillStyle = '#1f2430'; ctx.fillText(String(i), s.x + 7, s.y - 7); }
    });
  }

  /** Draws everything in `scene`. */
  draw(scene) {
    const ctx = this.ctx;
    ctx.setTransform(this.ratio, 0, 0, this.ratio, 0, 0);
    ctx.clearRect(0, 0, this.width, this.height);
    this.drawGrid(ctx);
    for (const o of scene.obstacles || []) this.obstacle(ctx, o);
    if (scene.overlay) {
      this.polyline(ctx, scene.overlay.mission, 'rgba(124,58,237,.35)', 2, [4, 4]);
      this.polyline(ctx, scene.overlay.track, '#7c3aed', 2);
    }
    const mission = scene.mission || [];
    this.polyline(ctx, mission, '#2563eb', 2);
    const target = scene.target ?? null;
    if (target !== null && mission[target]) {
      const s = this.toScreen(mission[target]);
      ctx.strokeStyle = 'rgba(220,38,38,.6)'; ctx.lineWidth = 1.5; ctx.setLineDash([3, 3]);
      ctx.beginPath(); ctx.arc(s.x, s.y, scene.dT * this.scale, 0, 2 * Math.PI); ctx.stroke(); ctx.setLineDash([]);
    }
    this.waypoints(ctx, mission, '#2563eb', { numbered: true, target });
    if (!scene.draftIsMission) {
      this.polyline(ctx, scene.draft, '#ea580c', 2, [6, 4]);
      this.waypoints(ctx, scene.draft, '#ea580c', { numbered: mission.length === 0, selected: scene.selected });
    }
    if (scene.stroke) this.polyline(ctx, scene.stroke, '#ea580c', 1.5);
    this.polyline(ctx, scene.trail, scene.stale ? '#b6bcc6' : '#16a34a', 2);
    if (scene.pose) this.robot(ctx, scene.pose, scene.stale);
  }

  obstacle(ctx, o) {
    ctx.fillStyle = 'rgba(107,114,128,.35)';
    ctx.beginPath();
    if (o.circle) {
      const s = this.toScreen(o.circle);
      ctx.arc(s.x, s.y, o.circle.r * this.scale, 0, 2 * Math.PI);
    } else if (o.rect) {
      const a = this.toScreen({ x: o.rect.x0, y: o.rect.y1 }), b = this.toScreen({ x: o.rect.x1, y: o.rect.y0 });
      ctx.rect(a.x, a.y, b.x - a.x, b.y - a.y);
    } else if (o.polygon) {
      o.polygon.points.forEach((p, i) => { const s = this.toScreen(p); if (i) ctx.lineTo(s.x, s.y); else ctx.moveTo(s.x, s.y); });
      ctx.closePath();
    }
    ctx.fill();
  }

  robot(ctx, pose, stale) {
    const s = this.toScreen(pose);
    const r = Math.max(4, ROBOT_RADIUS_MM * this.scale);
    ctx.fillStyle = stale ? 'rgba(156,163,175,.5)' : 'rgba(22,163,74,.25)';
    ctx.strokeStyle = stale ? '#9ca3af' : '#15803d';
    ctx.lineWidth = 2;
    ctx.beginPath(); ctx.arc(s.x, s.y, r, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
    ctx.beginPath(); ctx.moveTo(s.x, s.y); ctx.lineTo(s.x + Math.cos(pose.theta) * r * 1.4, s.y - Math.sin(pose.theta) * r * 1.4); ctx.stroke();
  }
}

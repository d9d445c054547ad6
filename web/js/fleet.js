// Every robot of the daemon, live: one telemetry socket each (the picked robot's at full
// rate, the others' at `OTHERS_HZ` poses a second), each robot's status, pose and trail (broken
// across gaps), and when its link was last up. Calls `onMessage(robot, message)` for each
// message, after the robot's state took it in.

import { api } from './api.js';
import { isDown, merge } from './status.js';
import { Telemetry } from './telemetry.js';
import { Trail } from './trail.js';

/** Pose rate of the robots not picked. */
const OTHERS_HZ = 10;

export class Fleet {
  constructor({ onMessage, onSocket, onList }) {
    Object.assign(this, { onMessage, onSocket, onList });
    this.robots = new Map(); // name → { name, status, pose, trail, socket, socketState, lastUpMs }
    this.picked = null;
  }

  /** Loads the robot list (again after a failure, every 2 s). */
  async load() {
    const list = await api('GET', '/api/robots');
    for (const status of list) {
      if (!this.robots.has(status.name)) {
        this.robots.set(status.name, {
          name: status.name, status, pose: status.pose ? { ...status.pose } : null,
          trail: new Trail(), socket: null, socketState: 'connecting',
          lastUpMs: status.link === 'connected' ? Date.now() : null,
        });
      }
    }
    this.onList([...this.robots.keys()]);
    if (!this.picked && list.length) this.pick(list[0].name);
    else for (const r of this.robots.values()) if (!r.socket) this.connect(r);
  }

  get(name) {
    return this.robots.get(name);
  }

  /** Makes `name` the picked robot: its socket at full rate, the previous one's decimated. */
  pick(name) {
    if (!this.robots.has(name) || this.picked === name) return;
    const previous = this.picked;
    this.picked = name;
    for (const r of this.robots.values()) {
      if (!r.socket || r.name === name || r.name === previous) this.connect(r);
    }
  }

  connect(robot) {
    robot.socket?.close();
    robot.socket = new Telemetry(robot.name, {
      hz: robot.name === this.picked ? null : OTHERS_HZ,
      message: (m) => this.take(robot, m),
      state: (text) => {
        robot.socketState = text;
        if (text !== 'live') robot.trail.breakHere();
        this.onSocket(robot, text);
      },
    });
  }

  take(robot, m) {
    const wasDown = isDown(robot.status);
    robot.status = merge(robot.status, m);
    if (m.type === 'hello' && robot.status?.pose) robot.pose = { ...robot.status.pose };
    if (m.type === 'pose') {
      robot.pose = m;
      robot.trail.add(m.x, m.y, m.t_ms, m.received_at_us / 1000);
    }
    if ((m.type === 'link' && m.state !== 'connected') || (m.type === 'robot' && m.rebooted)) robot.trail.breakHere();
    if (m.type === 'mission' && m.event === 'started') robot.trail.clear();
    if (!isDown(robot.status)) robot.lastUpMs = Date.now();
    this.onMessage(robot, m, { reconnected: wasDown && !isDown(robot.status) });
  }

  /** Every robot, for drawing. */
  /** Forgets the trails of the robots that drive no mission now (a run's trail belongs to the
   * arena it was driven in; a driving robot's trail is kept). */
  clearIdleTrails() {
    for (const robot of this.robots.values()) {
      const state = robot.status?.mission?.state;
      if (state !== 'running' && state !== 'paused') robot.trail.clear();
    }
  }

  list() {
    return [...this.robots.values()];
  }
}

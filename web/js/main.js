// The Waylink ground-station page: builds the parts (fleet, arena, tools, planner, waypoint
// table, mission, parameters, calibration, link, charts, runs, messages) and routes between them. Each
// robot has its own draft, with its undo history, kept when another robot is picked and (the
// path alone) across a reload. Each
// status message of the picked robot is rendered once; the arena and the charts are drawn at
// most once per animation frame, when something changed.

import { api } from './api.js';
import { ArenaView } from './arena.js';
import { CalibrationPanel } from './calibration.js';
import { ChartPanel } from './charts.js';
import { DraftStore } from './drafts.js';
import { PathEditor } from './editor.js';
import { Fleet } from './fleet.js';
import { bounds, obstacleCorners } from './geometry.js';
import { LinkPanel } from './link.js';
import { MessageBoard } from './messages.js';
import { MissionPanel } from './mission.js';
import { ParamsPanel } from './params.js';
import { Planner } from './planner.js';
import { RunsPanel } from './runs.js';
import { isDown, waypointLabel } from './status.js';
import { Tools } from './tools.js';
import { WaypointTable } from './waypoints.js';

const $ = (id) => document.getElementById(id);
let dirty = true;
const changed = () => { dirty = true; };

// Messages: shown until what makes them old (messages.js), each with a dismiss button.
const messageBoard = new MessageBoard();
function renderMessages() {
  $('messages').replaceChildren(...messageBoard.items.map((m) => {
    const item = document.createElement('li');
    item.dataset.scope = m.scope;
    const text = Object.assign(document.createElement('span'), { textContent: m.text });
    const close = Object.assign(document.createElement('button'), { type: 'button', textContent: '×', className: 'dismiss' });
    close.setAttribute('aria-label', '× dismiss this message');
    close.onclick = () => { messageBoard.dismiss(m.id); renderMessages(); };
    item.append(text);
    if (m.action) {
      const act = Object.assign(document.createElement('button'), { type: 'button', textContent: m.action.label, className: 'action' });
      act.onclick = () => { messageBoard.dismiss(m.id); m.action.run(); renderMessages(); };
      item.append(act);
    }
    item.append(close);
    return item;
  }));
}
const board = {
  show(text, scope, action) { messageBoard.show(text, scope, action); renderMessages(); },
  on(event) { messageBoard.on(event); renderMessages(); },
};

// Anything unexpected is shown to the operator (and counted for the browser tests).
const errors = [];
window.addEventListener('error', (event) => { errors.push(event.message); board.show(`unexpected error: ${event.message}`, 'page'); });
window.addEventListener('unhandledrejection', (event) => { errors.push(String(event.reason)); board.show(`unexpected error: ${event.reason}`, 'page'); });

const view = new ArenaView($('arena'));
const store = new DraftStore(localStorage);
/** Each robot's editing state while another robot is picked. */
const stashed = new Map();
const editor = new PathEditor((userEdit) => {
  if (userEdit) board.on('edit');
  if (mission.robot && !store.saveDraft(mission.robot, editor.points)) board.show('the browser refused to keep the draft: it is lost on a reload', 'edit');
  pathChanged();
});
const link = new LinkPanel();
const charts = new ChartPanel({
  cte: { canvas: $('chart-cte'), readout: $('chart-cte-readout') },
  v: { canvas: $('chart-v'), readout: $('chart-v-readout') },
  legendCte: $('legend-cte'), legendV: $('legend-v'), caption: $('charts-caption'), onChange: changed,
});
const fleet = new Fleet({
  onList: (names) => {
    const picker = $('robot-picker');
    picker.replaceChildren(...names.map((n) => new Option(n, n)));
    if (fleet.picked) picker.value = fleet.picked;
    changed();
  },
  onSocket: (robot, text) => { if (robot.name === fleet.picked) link.socket(text); changed(); },
  onMessage: (robot, m, { reconnected }) => { if (robot.name === fleet.picked) onPickedMessage(robot, m, reconnected); else changed(); },
});
const mission = new MissionPanel({
  editor, board,
  onMission: (points, adopt) => {
    if (adopt || !editor.points.length) editor.load(points);
    if (!view.fitted) fit();
    pathChanged();
  },
});
// Obstacles placed anew change the arena: the trails of finished runs would cross them.
const planner = new Planner({ editor, board, store, robot: () => (fleet.get(fleet.picked)?.pose ? fleet.picked : null), onChange: changed, onPlaced: () => fleet.clearIdleTrails() });
const params = new ParamsPanel({ api, board });
const calibration = new CalibrationPanel({ api, board, arena: () => planner.arena, onApplied: (robot) => params.setRobot(robot) });
const runs = new RunsPanel({ board, charts, onChange: () => { placeCharts(); changed(); } });

/** In one column (a phone: style.css sets `--one-column`), a replay is one timeline: the charts
 * come up under the arena and its scrubber, before the side panel; otherwise they follow the
 * side panel. Moved in the document, so that the focus goes in the order shown; the browser's
 * scroll anchoring keeps what is on the screen in place. */
function placeCharts() {
  const oneColumn = getComputedStyle(document.documentElement).getPropertyValue('--one-column').trim() === '1';
  const under = oneColumn && !$('replay-bar').hidden;
  const [charts, side] = [$('charts'), $('side')];
  if (under && charts.nextElementSibling !== side) side.before(charts);
  if (!under && side.nextElementSibling !== charts) side.after(charts);
}

/** The name of the draft's waypoint `i`: as the robot's mission names it while the draft begins
 * at the mission's added start ("start", then the operator's own numbers). */
function draftLabel(i) {
  const [a, b] = [editor.points[0], mission.points[0]];
  return waypointLabel(i, mission.startAdded && !!a && !!b && a.x === b.x && a.y === b.y);
}
const table = new WaypointTable({ editor, label: draftLabel });

/** Robots as the arena draws them. */
function robotsInScene() {
  return fleet.list().map((r) => ({
    name: r.name, label: r.name, pose: r.pose, segments: r.trail.segments, link: r.status?.link || 'connecting',
    picked: r.name === fleet.picked, stale: isDown(r.status) || r.socketState !== 'live',
  }));
}

const tools = new Tools({ view, editor, planner, mission, board, fit: () => fit(), onChange: changed });

/** Fits the view to the arena, the obstacles, the paths and the robots. */
function fit() {
  const arena = planner.arena;
  const box = bounds([
    { x: 0, y: 0 }, { x: arena.width, y: arena.height },
    ...planner.obstacles.flatMap(obstacleCorners), ...editor.points, ...mission.points,
    ...fleet.list().flatMap((r) => (r.pose ? [r.pose] : [])),
  ]);
  view.fit(box);
  changed();
}

function pathChanged() {
  mission.render();
  table.render();
  $('delete-point').disabled = editor.selected === null;
  $('undo').disabled = !editor.canUndo;
  $('redo').disabled = !editor.canRedo;
  $('arena-hint').hidden = editor.points.length > 0 || mission.points.length > 0;
  changed();
}

function pick(name) {
  if (!fleet.get(name)) return;
  if (mission.robot) stashed.set(mission.robot, editor.stash());
  fleet.pick(name);
  $('robot-picker').value = name;
  const robot = fleet.get(name);
  counts.picks++;
  liveRun = robot.status?.mission?.state === 'running' ? robot.status.run_id : null;
  charts.clearLive();
  mission.setRobot(name);
  editor.restore(stashed.get(name) ?? { points: store.draft(name) });
  runs.setRobot(name);
  params.setRobot(name);
  calibration.setRobot(name);
  link.socket(robot.socketState);
  renderStatus(robot);
}

/** Renders the picked robot's status: once per status message. */
function renderStatus(robot) {
  const s = robot.status;
  link.render(s);
  mission.render(s, robot.lastUpMs);
  charts.setParams(s?.params);
  document.body.dataset.link = s?.link || '';
  changed();
}

/** The run the live charts follow: from its `started` event (or, joining a run under way, its
 * id) to the event that ends it; null between runs. */
let liveRun = null;
let runsStarted = 0;
const RUN_ENDS = ['completed', 'aborted', 'failsafe', 'stalled'];

/** Status messages of the picked robot and robots picked, for the browser tests. */
const counts = { statusMessages: 0, picks: 0 };

function onPickedMessage(robot, m, reconnected) {
  if (reconnected) board.on('reconnect');
  switch (m.type) {
    case 'hello': case 'stats': case 'link': case 'upload':
      counts.statusMessages++;
      if (!liveRun && robot.status?.run_id && robot.status.mission?.state === 'running') liveRun = robot.status.run_id;
      renderStatus(robot);
      break;
    case 'pose': {
      charts.addLive(m, liveRun);
      $('pose-readout').textContent = `${robot.name}: x ${m.x.toFixed(1)} mm, y ${m.y.toFixed(1)} mm, θ ${(m.theta * 180 / Math.PI).toFixed(1)}°`;
      document.body.dataset.pose = `${m.x},${m.y},${m.theta}`;
      changed();
      break;
    }
    case 'mission':
      if (m.event === 'started') { liveRun = `started ${++runsStarted}`; charts.clearLive(); }
      if (RUN_ENDS.includes(m.event)) liveRun = null;
      if (m.event === 'started' || RUN_ENDS.includes(m.event)) { counts.statusMessages++; renderStatus(robot); }
      if (m.event === 'accepted') mission.loadMission();
      break;
    case 'run':
      runs.load();
      break;
    case 'command':
      mission.logCommand(m);
      break;
    default:
      break;
  }
}

$('robot-picker').onchange = (e) => pick(e.target.value);
$('help-button').onclick = () => $('help').showModal();

async function loadRobots() {
  try {
    await fleet.load();
    if (fleet.picked && !mission.robot) pick(fleet.picked);
  } catch (error) {
    board.show(`cannot list the robots: ${error.message}`, 'command');
    setTimeout(loadRobots, 2000);
  }
}

// The mission state's age during an outage ("last known: running, 8 s ago") ticks each second.
setInterval(() => {
  const robot = fleet.get(fleet.picked);
  if (robot && isDown(robot.status)) mission.render(undefined, robot.lastUpMs);
}, 1000);

function scene() {
  const s = fleet.get(fleet.picked)?.status;
  const preview = tools.preview();
  return {
    arena: planner.arena,
    obstacles: planner.obstacles,
    preview,
    selectedObstacle: planner.selected,
    clearance: planner.clearance,
    mission: mission.points,
    draft: editor.points,
    draftState: mission.draftState(),
    missionLabel: (i) => waypointLabel(i, mission.startAdded),
    draftLabel,
    selected: editor.selected,
    stroke: tools.stroke,
    cursor: tools.cursor,
    target: s?.mission?.state === 'running' || s?.mission?.state === 'paused' ? s.mission.target ?? null : null,
    dT: s?.params?.d_t,
    robots: robotsInScene(),
    run: runs.overlay(),
  };
}

function frame(now) {
  if (runs.tick(now)) dirty = true;
  if (dirty && view.width > 0) {
    dirty = false;
    if (!view.fitted) fit();
    view.draw(scene());
  }
  charts.draw();
  requestAnimationFrame(frame);
}

function resize() {
  placeCharts();
  if (view.resize() && !tools.userView) fit();
  charts.draw(true);
  changed();
}

new ResizeObserver(resize).observe($('arena'));
window.addEventListener('resize', resize);
params.ready().catch((error) => board.show(`the parameter table: ${error.message}`, 'command'));
resize();
loadRobots();
pathChanged();
requestAnimationFrame(frame);

// For the browser tests and anyone curious in the console: read-only views of the page.
window.waylink = {
  errors,
  view,
  get scene() { return scene(); },
  /** The robots' names and the waypoint numbers as last drawn. */
  get drawn() { return { labels: view.labels.map((l) => l.text), numbers: view.numbers }; },
  get picked() { return fleet.picked; },
  get messages() { return messageBoard.items.map((m) => ({ ...m })); },
  /** Status messages and picks, and the status renders they made (one each). */
  get renders() { return { ...counts, link: link.renders }; },
  robot: (name) => {
    const r = fleet.get(name);
    return r && { name, link: r.status?.link, pose: r.pose, trailPoints: r.trail.count, trailSegments: r.trail.segments.length };
  },
  charts: () => charts.summary(),
};

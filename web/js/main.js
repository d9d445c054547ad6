// The Waylink ground-station page: builds the parts (fleet, arena, tools, planner, waypoint
// table, mission, parameters, link, charts, runs, messages) and routes between them. Each
// status message of the picked robot is rendered once; the arena and the charts are drawn at
// most once per animation frame, when something changed.

import { api } from './api.js';
import { ArenaView } from './arena.js';
import { ChartPanel } from './charts.js';
import { PathEditor } from './editor.js';
import { Fleet } from './fleet.js';
import { bounds, obstacleCorners } from './geometry.js';
import { LinkPanel } from './link.js';
import { MessageBoard } from './messages.js';
import { MissionPanel } from './mission.js';
import { ParamsPanel } from './params.js';
import { Planner } from './planner.js';
import { RunsPanel } from './runs.js';
import { isDown } from './status.js';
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
    close.setAttribute('aria-label', 'dismiss this message');
    close.onclick = () => { messageBoard.dismiss(m.id); renderMessages(); };
    item.append(text, close);
    return item;
  }));
}
const board = {
  show(text, scope) { messageBoard.show(text, scope); renderMessages(); },
  on(event) { messageBoard.on(event); renderMessages(); },
};

// Anything unexpected is shown to the operator (and counted for the browser tests).
const errors = [];
window.addEventListener('error', (event) => { errors.push(event.message); board.show(`unexpected error: ${event.message}`, 'page'); });
window.addEventListener('unhandledrejection', (event) => { errors.push(String(event.reason)); board.show(`unexpected error: ${event.reason}`, 'page'); });

const view = new ArenaView($('arena'));
const editor = new PathEditor((userEdit) => {
  if (userEdit) board.on('edit');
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
const planner = new Planner({ editor, board, robot: () => (fleet.get(fleet.picked)?.pose ? fleet.picked : null), onChange: changed });
const params = new ParamsPanel({ api, board });
const runs = new RunsPanel({ board, charts, onChange: changed });
const table = new WaypointTable({ editor });

/** Robots as the arena draws them. */
function robotsInScene() {
  return fleet.list().map((r) => ({
    name: r.name, label: r.name, pose: r.pose, segments: r.trail.segments, link: r.status?.link || 'connecting',
    picked: r.name === fleet.picked, stale: isDown(r.status) || r.socketState !== 'live',
  }));
}

const tools = new Tools({
  view, editor, planner, mission, board, robots: robotsInScene, pick: (name) => pick(name), fit: () => fit(), onChange: changed,
});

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
  fleet.pick(name);
  $('robot-picker').value = name;
  const robot = fleet.get(name);
  counts.picks++;
  liveRun = robot.status?.mission?.state === 'running' ? robot.status.run_id : null;
  charts.clearLive();
  editor.load([]);
  mission.setRobot(name);
  runs.setRobot(name);
  params.setRobot(name);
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
    selected: editor.selected,
    stroke: tools.stroke,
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

// A third-party VDA 5050 master against Waylink: vda-5050-lib's MasterController (2.0.0, with
// inbound and outbound validation of every message against the library's own schemas) drives
// two emulated robots. Started by tests/tests/vda5050_lib.rs with the broker's URL and the two
// serial numbers; it prints one line per step and exits 0 when every step passed, 1 (with the
// reason) at the first that did not. Each step has its own deadline.
//
//   node tests/vda5050/master.js mqtt://127.0.0.1:PORT r1 r2
"use strict";

const { MasterController, Topic, BlockingType, ConnectionState } = require("vda-5050-lib");

const [brokerUrl, first, second] = process.argv.slice(2);
const STEP_MS = 20000;
const manufacturer = "waylink";
const agv1 = { manufacturer, serialNumber: first };
const agv2 = { manufacturer, serialNumber: second };

function step(what) {
  console.log(`step: ${what}`);
}

function fail(message) {
  console.error(`FAILED: ${message}`);
  process.exit(1);
}

/** Resolves when `check()` answers a value other than undefined; polls every 20 ms. */
function until(what, check) {
  return new Promise((resolve) => {
    const deadline = Date.now() + STEP_MS;
    const poll = () => {
      const value = check();
      if (value !== undefined) {
        resolve(value);
      } else if (Date.now() > deadline) {
        fail(`${what}: not within ${STEP_MS} ms`);
      } else {
        setTimeout(poll, 20);
      }
    };
    poll();
  });
}

/** A promise and the functions that settle it, for the library's callbacks. */
function deferred() {
  let resolve;
  let reject;
  const promise = new Promise((res, rej) => {
    resolve = res;
    reject = rej;
  });
  return { promise, resolve, reject };
}

function within(what, promise) {
  const timer = new Promise((_, reject) => {
    setTimeout(() => reject(new Error(`not within ${STEP_MS} ms`)), STEP_MS).unref();
  });
  return Promise.race([promise, timer]).catch((error) => fail(`${what}: ${error.message}`));
}

let nextId = 0;
function id(prefix) {
  nextId += 1;
  return `${prefix}-${nextId}`;
}

function node(nodeId, sequenceId, [x, y]) {
  return {
    nodeId, sequenceId, released: true, actions: [],
    nodePosition: { x, y, mapId: "arena", allowedDeviationXY: 0.05 },
  };
}

function edge(edgeId, sequenceId, startNodeId, endNodeId) {
  return { edgeId, sequenceId, released: true, startNodeId, endNodeId, actions: [] };
}

/** Nodes through `points` from sequence id `from`, with the edges between them. */
function route(prefix, from, points) {
  const nodes = points.map((p, i) => node(`${prefix}${from / 2 + i}`, from + 2 * i, p));
  const edges = nodes.slice(1).map((n, i) =>
    edge(`${nodes[i].nodeId}-${n.nodeId}`, from + 2 * i + 1, nodes[i].nodeId, n.nodeId));
  return { nodes, edges };
}

/** Assigns `order`; resolves with the order's end (whether it ended with an error). */
async function assign(controller, agv, order) {
  const processed = deferred();
  await controller.assignOrder(agv, order, {
    onOrderProcessed: (withError, byCancelation, active, context) => {
      if (!active) processed.resolve({ withError, byCancelation, state: context.state });
    },
    onNodeTraversed: (traversed) => console.log(`  ${order.orderId}: ${traversed.nodeId} traversed`),
  });
  return processed.promise;
}

/** Initiates one instant action; resolves with its final action state. */
async function instant(controller, agv, actionType, actionParameters = []) {
  const done = deferred();
  const action = { actionId: id(actionType), actionType, blockingType: BlockingType.Hard, actionParameters };
  await controller.initiateInstantActions(agv, { instantActions: [action] }, {
    onActionStateChanged: (actionState, withError) => {
      if (actionState.actionStatus === "FINISHED" || actionState.actionStatus === "FAILED") {
        done.resolve({ actionState, withError });
      }
    },
    onActionError: (error) => done.reject(new Error(`${actionType} refused: ${JSON.stringify(error)}`)),
  });
  return done.promise;
}

async function main() {
  const controller = new MasterController({
    interfaceName: "uagv",
    transport: { brokerUrl },
    vdaVersion: "2.0.0",
    topicObjectValidation: { inbound: true, outbound: true },
  }, {});
  const states = new Map();
  const connections = new Map();
  const factsheets = [];
  controller.trackAgvs((agv, state) => connections.set(agv.serialNumber, state));
  const drives = (agv, order) => {
    const state = states.get(agv.serialNumber);
    return state && state.orderId === order.orderId && state.driving ? true : undefined;
  };
  await within("connecting to the broker", controller.start());
  await controller.subscribe(Topic.State, { manufacturer }, (state, agv) => states.set(agv.serialNumber, state));
  await controller.subscribe(Topic.Factsheet, { manufacturer }, (sheet) => factsheets.push(sheet));

  step("tracks two robots");
  for (const agv of [agv1, agv2]) {
    await until(`${agv.serialNumber} ONLINE`, () =>
      connections.get(agv.serialNumber) === ConnectionState.Online ? true : undefined);
    // The state is not retained: a master that subscribes after the vehicle connected asks.
    await within("stateRequest", instant(controller, agv, "stateRequest"));
    await until(`${agv.serialNumber} positioned`, () => {
      const state = states.get(agv.serialNumber);
      return state && state.agvPosition && state.agvPosition.positionInitialized ? true : undefined;
    });
  }

  step("assigns an order of three nodes and updates it");
  const home = [0.2, 0.2];
  const base = route("n", 0, [home, [0.4, 0.2], [0.4, 0.35]]);
  const order = { orderId: id("order"), orderUpdateId: 0, ...base };
  const first = await within("the order", assign(controller, agv1, order));
  if (first.withError) fail(`the order ended with an error: ${JSON.stringify(first.withError)}`);
  const update = route("n", 4, [[0.4, 0.35], [0.25, 0.35]]);
  const updated = { orderId: order.orderId, orderUpdateId: 1, ...update };
  step("sees the update finish");
  const ended = await within("the update", assign(controller, agv1, updated));
  if (ended.withError) fail(`the update ended with an error: ${JSON.stringify(ended.withError)}`);
  if (ended.state.lastNodeId !== "n3") fail(`the update ended at ${ended.state.lastNodeId}, not n3`);

  step("pauses and resumes the robot");
  const longer = { orderId: id("order"), orderUpdateId: 0, ...route("p", 0, [[0.25, 0.35], [0.9, 0.35]]) };
  const paused = assign(controller, agv1, longer);
  await until("driving", () => drives(agv1, longer));
  const pause = await within("startPause", instant(controller, agv1, "startPause"));
  if (pause.withError) fail(`startPause failed: ${JSON.stringify(pause.withError)}`);
  await until("paused and standing", () => {
    const state = states.get(agv1.serialNumber);
    return state.paused && !state.driving ? true : undefined;
  });
  const resume = await within("stopPause", instant(controller, agv1, "stopPause"));
  if (resume.withError) fail(`stopPause failed: ${JSON.stringify(resume.withError)}`);
  const afterPause = await within("the paused order", paused);
  if (afterPause.withError) fail(`the paused order ended with an error: ${JSON.stringify(afterPause.withError)}`);

  step("cancels an order");
  const far = { orderId: id("order"), orderUpdateId: 0, ...route("c", 0, [home, [1.9, 0.2], [1.9, 1.9]]) };
  const cancelled = assign(controller, agv2, far);
  await until("the second robot driving", () => drives(agv2, far));
  const cancel = await within("cancelOrder", instant(controller, agv2, "cancelOrder"));
  if (cancel.withError) fail(`cancelOrder failed: ${JSON.stringify(cancel.withError)}`);
  const end = await within("the cancelled order", cancelled);
  if (!end.byCancelation) fail("the order did not end by its cancellation");

  step("requests a factsheet");
  const before = factsheets.length;
  const request = await within("factsheetRequest", instant(controller, agv2, "factsheetRequest"));
  if (request.withError) fail(`factsheetRequest failed: ${JSON.stringify(request.withError)}`);
  const sheet = await until("the factsheet", () => (factsheets.length > before ? factsheets.at(-1) : undefined));
  if (sheet.serialNumber !== second) fail(`a factsheet of ${sheet.serialNumber}`);

  await controller.stop();
  console.log("all steps passed");
  process.exit(0);
}

process.on("unhandledRejection", (error) => fail(String(error && error.stack || error)));
main().catch((error) => fail(String(error && error.stack || error)));

// Unit tests of web/js/messages.js: what makes a message old, and what does not.
import test from 'node:test';
import assert from 'node:assert/strict';
import { MAX_MESSAGES, MessageBoard } from '../../web/js/messages.js';

const texts = (board) => board.items.map((m) => m.text);

test('an import error stays through status updates until the next edit', () => {
  const board = new MessageBoard();
  board.show('path.csv: line 3: `500,abc` is not two numbers', 'edit');
  board.on('status');
  board.on('command');
  board.on('reconnect');
  assert.deepEqual(texts(board), ['path.csv: line 3: `500,abc` is not two numbers']);
  board.on('edit');
  assert.deepEqual(texts(board), []);
});

test('a refused command stays until the next command, an edit or the link coming back', () => {
  for (const ending of ['command', 'edit', 'reconnect']) {
    const board = new MessageBoard();
    board.show('the robot is not connected', 'command');
    board.on('status');
    assert.equal(board.items.length, 1);
    board.on(ending);
    assert.equal(board.items.length, 0, ending);
  }
});

test('a page message stays until dismissed; any message can be dismissed', () => {
  const board = new MessageBoard();
  const page = board.show('unexpected error: boom', 'page');
  const edit = board.show('plan refused: no path', 'edit');
  for (const e of ['edit', 'command', 'reconnect']) board.on(e);
  assert.deepEqual(texts(board), ['unexpected error: boom']);
  board.dismiss(page);
  assert.deepEqual(texts(board), []);
  board.dismiss(edit);
});

test('the same text replaces the older one; the oldest goes past the limit', () => {
  const board = new MessageBoard();
  board.show('a');
  board.show('b');
  board.show('a');
  assert.deepEqual(texts(board), ['b', 'a']);
  for (let i = 0; i < MAX_MESSAGES + 2; i++) board.show(`m${i}`);
  assert.equal(board.items.length, MAX_MESSAGES);
  assert.equal(board.items[0].text, 'm2');
});

test('an undo message carries its action and ends at the next change of the obstacles or command', () => {
  for (const ending of ['obstacles', 'command']) {
    const board = new MessageBoard();
    let undone = 0;
    board.show('removed obstacle 0', 'undo', { label: 'Undo', run: () => { undone++; } });
    board.on('edit');
    board.on('reconnect');
    assert.deepEqual(texts(board), ['removed obstacle 0']);
    board.items[0].action.run();
    assert.equal(undone, 1);
    board.on(ending);
    assert.deepEqual(texts(board), [], ending);
  }
});

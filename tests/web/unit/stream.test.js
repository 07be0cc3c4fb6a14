// The stream client's pure parts (web/js/stream.js) and problem+json errors (web/js/api.js).
import test from 'node:test';
import assert from 'node:assert/strict';
import { backoffMs, streamUrl, TOPICS } from '../../../web/js/stream.js';
import { errorFrom, ApiError } from '../../../web/js/api.js';

test('reconnect backoff: 0.5 s doubling, at most 5 s', () => {
  assert.deepEqual([0, 1, 2, 3, 4, 10].map(backoffMs), [500, 1000, 2000, 4000, 5000, 5000]);
});

test('the stream URL follows the page scheme and carries the key and topics', () => {
  assert.equal(streamUrl({ protocol: 'http:', host: 'h:8080' }, 'a b', ['grid']), 'ws://h:8080/api/v1/stream?key=a%20b&topics=grid');
  assert.match(streamUrl({ protocol: 'https:', host: 'x' }, 'k'), /^wss:\/\/x\/api\/v1\/stream\?key=k&topics=/);
  assert.ok(TOPICS.includes('missions'));
});

test('problem+json becomes words an operator can read', async () => {
  const r = new Response(JSON.stringify({ type: 'about:blank', title: 'Unprocessable Entity', status: 422, detail: 'the goal is inside an obstacle', field: 'goal' }),
    { status: 422, headers: { 'Content-Type': 'application/problem+json' } });
  const e = await errorFrom(r);
  assert.ok(e instanceof ApiError);
  assert.equal(e.status, 422);
  assert.equal(e.describe(), 'Unprocessable Entity: the goal is inside an obstacle (goal)');
  const plain = await errorFrom(new Response('upstream broke', { status: 502, statusText: 'Bad Gateway' }));
  assert.equal(plain.describe(), 'Bad Gateway: upstream broke');
});

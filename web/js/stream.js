// The WebSocket stream of agvd with reconnection: every (re)connect brings fresh snapshots.

import { decodeGridFrame } from './grid.js';

export const TOPICS = ['vehicles', 'paths', 'grid', 'scans', 'missions', 'events'];

/// Delay before reconnect attempt `n` (0-based): 0.5 s doubling to at most 5 s.
export function backoffMs(n) {
  return Math.min(5000, 500 * 2 ** Math.min(n, 4));
}

/// The stream's URL for this page: ws: or wss: like the page, the key as a query parameter
/// (browsers cannot set headers on a WebSocket).
export function streamUrl(location, key, topics = TOPICS) {
  const scheme = location.protocol === 'https:' ? 'wss:' : 'ws:';
  return `${scheme}//${location.host}/api/v1/stream?key=${encodeURIComponent(key)}&topics=${topics.join(',')}`;
}

export class Stream {
  /// handlers: onOpen(), onClose(reason), onMessage(json), onGrid(frame), onGap(topic, expected, got)
  constructor(url, handlers) {
    this.url = url;
    this.handlers = handlers;
    this.attempt = 0;
    this.lastSeq = 0;
    this.stopped = false;
    this.ws = null;
    this.timer = null;
  }

  start() {
    this.stopped = false;
    this.connect();
  }

  stop() {
    this.stopped = true;
    clearTimeout(this.timer);
    if (this.ws) this.ws.close();
  }

  connect() {
    const ws = new WebSocket(this.url);
    ws.binaryType = 'arraybuffer';
    this.ws = ws;
    this.lastSeq = 0;
    ws.onopen = () => {
      this.attempt = 0;
      this.handlers.onOpen?.();
    };
    ws.onmessage = (ev) => {
      if (typeof ev.data === 'string') {
        let msg;
        try {
          msg = JSON.parse(ev.data);
        } catch {
          this.handlers.onError?.('the stream sent text that is not JSON');
          return;
        }
        if (msg.error) {
          this.handlers.onError?.(msg.error);
          return;
        }
        this.checkSeq(msg.seq, msg.topic);
        this.handlers.onMessage?.(msg);
      } else {
        try {
          const frame = decodeGridFrame(ev.data);
          this.checkSeq(frame.seq, 'grid');
          this.handlers.onGrid?.(frame);
        } catch (e) {
          this.handlers.onError?.(e.message);
        }
      }
    };
    ws.onclose = (ev) => {
      if (this.ws !== ws) return;
      this.handlers.onClose?.(ev.reason || `code ${ev.code}`);
      if (!this.stopped) this.timer = setTimeout(() => this.connect(), backoffMs(this.attempt++));
    };
  }

  checkSeq(seq, topic) {
    if (typeof seq !== 'number') return;
    if (this.lastSeq && seq !== this.lastSeq + 1) this.handlers.onGap?.(topic, this.lastSeq + 1, seq);
    this.lastSeq = seq;
  }

  /// Asks for fresh snapshots of `topics` (after a gap).
  snapshot(topics) {
    if (this.ws && this.ws.readyState === WebSocket.OPEN) this.ws.send(JSON.stringify({ snapshot: topics }));
  }
}

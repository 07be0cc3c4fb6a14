// The operator's UI: sign-in, the live map, dispatch, missions, vehicles, events, tracking.
// Uses only agvd's REST API and its WebSocket stream, like any other client.

import { Api, ApiError } from './api.js';
import { Stream, streamUrl } from './stream.js';
import { MapView, STATE_COLORS } from './map.js';
import { dragHeading, trafficText } from './view.js';
import { drawTrackingChart } from './chart.js';

const $ = (id) => document.getElementById(id);
const KEY_STORAGE = 'agvd.key';
const ROLE_RANK = { viewer: 0, operator: 1, admin: 2 };

const ui = {
  api: null,
  session: null,
  stream: null,
  map: null,
  vehicles: [],
  stations: [],
  goal: null,              // {x, y, theta} clicked on the map
  mode: 'pan',
  missionCursor: null,     // the cursor of the page shown (null: newest)
  nextCursor: null,
  selectedMission: null,
  tracking: { vehicle: null, mission: null, samples: [] },
  events: [],
  alarms: 0,
  online: false,
};
window.agvUi = ui;  // for the end-to-end tests and for curious operators in the console

// --- messages ------------------------------------------------------------------------------

let toastTimer = null;
function toast(text, kind = 'error') {
  const t = $('toast');
  t.textContent = text;
  t.className = `toast ${kind === 'info' ? 'info' : ''}`;
  t.hidden = false;
  clearTimeout(toastTimer);
  toastTimer = setTimeout(() => { t.hidden = true; }, kind === 'info' ? 3000 : 8000);
}

function showError(e, where) {
  const text = e instanceof ApiError ? e.describe() : String(e.message || e);
  if (where) where.textContent = text;
  toast(text);
  addEvent({ time: new Date().toISOString(), message: text, level: 'error' });
}

function addEvent(ev) {
  ui.events.unshift(ev);
  if (ui.events.length > 200) ui.events.length = 200;
  const li = document.createElement('li');
  li.className = ev.level === 'alarm' || ev.level === 'error' ? 'alarm' : '';
  const time = ev.time ? new Date(ev.time).toLocaleTimeString() : '';
  li.textContent = `${time} ${ev.message}`;
  const list = $('events');
  list.prepend(li);
  while (list.children.length > 200) list.lastChild.remove();
}

function raiseAlarm(message) {
  ui.alarms++;
  const b = $('alarm-banner');
  b.textContent = `⚠ ${message}${ui.alarms > 1 ? ` (+${ui.alarms - 1} more)` : ''}`;
  b.hidden = false;
}

// --- sign-in -------------------------------------------------------------------------------

async function signIn(key) {
  const api = new Api(key);
  const session = await api.session();  // a wrong key fails here, in words
  ui.api = api;
  ui.session = session;
  sessionStorage.setItem(KEY_STORAGE, key);
  $('signin').hidden = true;
  $('app').hidden = false;
  $('who').textContent = `${session.name} (${session.role})`;
  const operator = ROLE_RANK[session.role] >= ROLE_RANK.operator;
  for (const el of document.querySelectorAll('.operator')) el.hidden = !operator;
  for (const el of document.querySelectorAll('.sim')) el.hidden = !operator || !session.simulation;
  if (!ui.map) setUpMap();
  ui.map.resize();
  await refreshAll();
  startStream(key);
}

function signOut() {
  sessionStorage.removeItem(KEY_STORAGE);
  if (ui.stream) ui.stream.stop();
  location.reload();
}

$('signin-form').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  $('signin-error').textContent = '';
  $('signin-button').disabled = true;
  try {
    await signIn($('key').value.trim());
  } catch (e) {
    $('signin-error').textContent = e instanceof ApiError
      ? (e.status === 401 ? `That key was refused: ${e.detail || e.title}` : e.describe())
      : String(e.message || e);
  } finally {
    $('signin-button').disabled = false;
  }
});
$('signout').addEventListener('click', signOut);

// --- data ----------------------------------------------------------------------------------

async function refreshAll() {
  const [vehicles, stations] = await Promise.all([ui.api.vehicles(), ui.api.stations()]);
  ui.stations = stations.items || stations;
  ui.map.setStations(ui.stations);
  fillSelect($('d-station'), ui.stations.map((s) => s.name), 'clicked on the map');
  setVehicles(vehicles.items || vehicles);
  await loadMissions();
}

function fillSelect(select, values, emptyLabel) {
  const keep = select.value;
  select.replaceChildren(new Option(emptyLabel, ''), ...values.map((v) => new Option(v, v)));
  if (values.includes(keep)) select.value = keep;
}

function setVehicles(list) {
  const ids = list.map((v) => v.id).join(',');
  if (ids !== ui.vehicles.map((v) => v.id).join(',')) {
    fillSelect($('d-vehicle'), list.map((v) => v.id), 'the fleet chooses');
    fillSelect($('m-vehicle'), list.map((v) => v.id), 'every vehicle');
    fillSelect($('follow'), list.map((v) => v.id), '—');
  }
  ui.vehicles = list;
  ui.map.setVehicles(list);
  renderVehicles();
  updateTracking();
}

function fmt(n, digits = 2) { return typeof n === 'number' ? n.toFixed(digits) : '–'; }

function renderVehicles() {
  const box = $('vehicles');
  const operator = ROLE_RANK[ui.session.role] >= ROLE_RANK.operator;
  for (const v of ui.vehicles) {
    let card = box.querySelector(`[data-id="${CSS.escape(v.id)}"]`);
    if (!card) {
      card = document.createElement('div');
      card.className = 'vehicle';
      card.dataset.id = v.id;
      card.innerHTML = `<div class="head"><strong></strong><span class="state"></span><span class="mission muted"></span></div>
        <div class="body"><div class="pose"></div><div class="links"></div><div class="loc"></div></div>
        <div class="actions"></div>`;
      card.querySelector('strong').textContent = v.id;
      if (operator) {
        for (const action of ['pause', 'resume', 'stop', 'resetError']) {
          const b = document.createElement('button');
          b.type = 'button';
          b.textContent = action === 'resetError' ? 'reset error' : action;
          b.dataset.action = action;
          b.addEventListener('click', async () => {
            try {
              await ui.api.vehicleAction(v.id, action);
              toast(`${v.id}: ${action}`, 'info');
            } catch (e) {
              showError(e);
            }
          });
          card.querySelector('.actions').append(b);
        }
      }
      card.addEventListener('click', (ev) => {
        if (ev.target.tagName !== 'BUTTON') selectTrackingVehicle(v.id);
      });
      box.append(card);
    }
    const st = card.querySelector('.state');
    st.textContent = v.state;
    st.style.background = STATE_COLORS[v.state] || '#546e7a';
    card.dataset.state = v.state;
    const traffic = trafficText(v.traffic);
    card.querySelector('.mission').textContent = (v.missionId ? `mission ${v.missionId}` : '') + (traffic ? ` · ${traffic}` : '');
    card.dataset.traffic = v.traffic?.state || 'free';
    card.querySelector('.pose').textContent =
      `x ${fmt(v.pose.x)} m  y ${fmt(v.pose.y)} m  θ ${fmt(v.pose.theta)} rad  ${fmt(v.speed)} m/s`;
    const links = card.querySelector('.links');
    links.replaceChildren(...Object.entries(v.links || {}).map(([dev, s]) => {
      const span = document.createElement('span');
      span.className = `link-${s}`;
      span.textContent = `${dev} ${s}`;
      return span;
    }));
    const loc = v.localization || {};
    card.querySelector('.loc').textContent = loc.localized
      ? `localized ±${fmt((loc.positionSigmaM || 0) * 100, 1)} cm${loc.deadReckoning ? ', dead reckoning (no NAV200 fix)' : ''}`
      : 'not localized';
    if (v.error) card.querySelector('.loc').textContent += ` — ${v.error}`;
  }
}

// --- tracking chart ------------------------------------------------------------------------

function selectTrackingVehicle(id) {
  ui.tracking = { vehicle: id, mission: null, samples: [], pinned: true };
  updateTracking();
}

function updateTracking() {
  const t = ui.tracking;
  const current = ui.vehicles.find((x) => x.id === t.vehicle);
  if (!t.pinned && ui.vehicles.length && !(current && current.missionId)) {
    // Unless the operator picked one (a click on its card): a vehicle on a mission, else the first.
    const busy = ui.vehicles.find((v) => v.missionId);
    if (busy || !current) {
      const id = (busy || ui.vehicles[0]).id;
      if (id !== t.vehicle) Object.assign(t, { vehicle: id, mission: null, samples: [] });
    }
  }
  const v = ui.vehicles.find((x) => x.id === t.vehicle);
  if (!v) return;
  if (v.missionId && v.missionId !== t.mission) {
    t.mission = v.missionId;  // a new mission: a new chart (the last one stays until then)
    t.samples = [];
  }
  if (v.missionId && v.tracking) t.samples.push({ t: Date.now(), e: v.tracking.errorM });
  if (t.samples.length > 3000) t.samples.splice(0, t.samples.length - 3000);
  $('tracking-vehicle').textContent = `${v.id}${t.mission ? `, mission ${t.mission}` : ''}`;
  const tr = v.tracking || {};
  $('tracking-stats').textContent =
    `now ${fmt((tr.errorM || 0) * 100, 1)} cm, max ${fmt((tr.maxM || 0) * 100, 1)} cm, RMS ${fmt((tr.rmsM || 0) * 100, 1)} cm; ` +
    `${v.replans ?? 0} re-plans, last ${fmt(v.lastReplanUs || 0, 0)} µs`;
  drawTrackingChart($('tracking'), t.samples);
}

// --- missions ------------------------------------------------------------------------------

function progressOf(m) {
  const steps = m.steps ? m.steps.length : 1;
  const done = Math.min(steps, m.currentStep ?? m.step ?? 0);
  return m.state === 'completed' ? `${steps}/${steps}` : `${done}/${steps}`;
}

async function loadMissions(cursor = ui.missionCursor) {
  try {
    const page = await ui.api.missions({ state: $('m-state').value, vehicleId: $('m-vehicle').value, cursor, limit: 15 });
    ui.missionCursor = cursor;
    ui.nextCursor = page.nextCursor || null;
    $('m-more').disabled = !ui.nextCursor;
    renderMissions(page.items);
  } catch (e) {
    showError(e);
  }
}

function renderMissions(items) {
  const operator = ROLE_RANK[ui.session.role] >= ROLE_RANK.operator;
  const rows = items.map((m) => {
    const tr = document.createElement('tr');
    tr.dataset.id = m.id;
    tr.dataset.state = m.state;
    if (ui.selectedMission === m.id) tr.className = 'selected';
    const cells = [m.id, m.state, m.vehicleId || '–', progressOf(m)];
    for (const [i, text] of cells.entries()) {
      const td = document.createElement('td');
      td.textContent = text;
      if (i === 1) td.className = `state-${m.state}`;
      tr.append(td);
    }
    const td = document.createElement('td');
    const final = ['completed', 'failed', 'cancelled'].includes(m.state);
    if (operator && !final) {
      const b = document.createElement('button');
      b.type = 'button';
      b.className = 'cancel';
      b.textContent = 'cancel';
      b.addEventListener('click', async (ev) => {
        ev.stopPropagation();
        try {
          await ui.api.cancelMission(m.id);
          toast(`mission ${m.id} cancelled`, 'info');
          await loadMissions();
        } catch (e) {
          showError(e);
        }
      });
      td.append(b);
    }
    tr.append(td);
    tr.addEventListener('click', () => showMission(m.id));
    return tr;
  });
  $('missions').replaceChildren(...rows);
}

async function showMission(id) {
  ui.selectedMission = id;
  for (const tr of $('missions').children) tr.classList.toggle('selected', Number(tr.dataset.id) === id);
  try {
    const m = await ui.api.mission(id);
    const box = $('mission-detail');
    box.hidden = false;
    const head = document.createElement('div');
    head.innerHTML = '<strong></strong> <span></span>';
    head.querySelector('strong').textContent = `Mission ${m.id}`;
    head.querySelector('span').textContent =
      `${m.state}${m.vehicleId ? ` on ${m.vehicleId}` : ''}, priority ${m.priority ?? 0}` +
      (m.failureReason ? ` — ${m.failureReason}` : '');
    const list = document.createElement('ol');
    for (const e of m.events || []) {
      const li = document.createElement('li');
      li.textContent = `${new Date(e.time).toLocaleTimeString()} ${e.state}${e.reason ? `: ${e.reason}` : ''}`;
      list.append(li);
    }
    box.replaceChildren(head, list);
  } catch (e) {
    showError(e);
  }
}

let missionReload = null;
function missionsChanged() {
  clearTimeout(missionReload);
  missionReload = setTimeout(() => {
    loadMissions();
    if (ui.selectedMission) showMission(ui.selectedMission);
  }, 250);
}

$('m-state').addEventListener('change', () => loadMissions(null));
$('m-vehicle').addEventListener('change', () => loadMissions(null));
$('m-newest').addEventListener('click', () => loadMissions(null));
$('m-more').addEventListener('click', () => loadMissions(ui.nextCursor));

// --- dispatch ------------------------------------------------------------------------------

function showGoal() {
  const g = ui.goal;
  $('d-goal').textContent = g
    ? `goal x ${fmt(g.x)} m, y ${fmt(g.y)} m${g.theta !== null ? `, heading ${fmt(g.theta)} rad` : ''}`
    : 'no goal yet: pick a station, or “Set goal” and click on the map';
  ui.map.goalMarker = g;
  ui.map.dirty = true;
}

$('d-station').addEventListener('change', () => {
  if ($('d-station').value) {
    ui.goal = null;
    showGoal();
    $('d-goal').textContent = `station ${$('d-station').value}`;
  }
});

$('dispatch-form').addEventListener('submit', async (ev) => {
  ev.preventDefault();
  $('d-error').textContent = '';
  const body = {};
  if ($('d-station').value) {
    body.station = $('d-station').value;
  } else if (ui.goal) {
    body.goal = { x: ui.goal.x, y: ui.goal.y };
    if (ui.goal.theta !== null) body.goal.theta = ui.goal.theta;
  } else {
    $('d-error').textContent = 'Pick a station or click a goal on the map first.';
    return;
  }
  if ($('d-vehicle').value) body.vehicleId = $('d-vehicle').value;
  const priority = Number($('d-priority').value || 0);
  if (priority) body.priority = priority;
  $('d-send').disabled = true;
  try {
    const m = await ui.api.createMission(body);
    toast(`mission ${m.id} ${m.state}`, 'info');
    addEvent({ time: new Date().toISOString(), message: `mission ${m.id} sent` });
    await loadMissions(null);
  } catch (e) {
    showError(e, $('d-error'));
  } finally {
    $('d-send').disabled = false;
  }
});

// --- the map: pan, zoom, tools ---------------------------------------------------------------

function setMode(mode) {
  ui.mode = mode;
  for (const b of document.querySelectorAll('[data-mode]')) b.classList.toggle('active', b.dataset.mode === mode);
  $('map').classList.toggle('tool', mode !== 'pan');
}

function setUpMap() {
  const canvas = $('map');
  ui.map = new MapView(canvas);
  for (const b of document.querySelectorAll('[data-mode]')) b.addEventListener('click', () => setMode(b.dataset.mode));
  for (const c of document.querySelectorAll('[data-layer]')) c.addEventListener('change', () => ui.map.setLayer(c.dataset.layer, c.checked));
  $('fit').addEventListener('click', () => {
    $('follow').value = '';
    ui.map.follow = null;
    ui.map.fit();
  });
  $('follow').addEventListener('change', () => { ui.map.follow = $('follow').value || null; ui.map.dirty = true; });

  let press = null;  // {sx, sy, world, button}
  const local = (ev) => {
    const r = canvas.getBoundingClientRect();
    return { sx: ev.clientX - r.left, sy: ev.clientY - r.top };
  };
  canvas.addEventListener('pointerdown', (ev) => {
    const { sx, sy } = local(ev);
    press = { sx, sy, last: { sx, sy }, world: ui.map.view.screenToWorld(sx, sy), pan: ui.mode === 'pan' || ev.button !== 0 };
    canvas.setPointerCapture(ev.pointerId);
  });
  canvas.addEventListener('pointermove', (ev) => {
    const { sx, sy } = local(ev);
    const w = ui.map.view.screenToWorld(sx, sy);
    $('cursor').textContent = `x ${w.x.toFixed(2)} m, y ${w.y.toFixed(2)} m`;
    if (!press) return;
    if (press.pan) {
      ui.map.follow = null;
      $('follow').value = '';
      ui.map.view.pan(sx - press.last.sx, sy - press.last.sy);
      press.last = { sx, sy };
      ui.map.dirty = true;
    } else if (ui.mode === 'goal') {
      ui.map.goalMarker = { ...press.world, theta: dragHeading(press.world, w) };
      ui.map.dirty = true;
    }
  });
  canvas.addEventListener('pointerup', async (ev) => {
    if (!press) return;
    const p = press;
    press = null;
    if (p.pan) return;
    const { sx, sy } = local(ev);
    const w = ui.map.view.screenToWorld(sx, sy);
    try {
      if (ui.mode === 'goal') {
        $('d-station').value = '';
        ui.goal = { x: p.world.x, y: p.world.y, theta: dragHeading(p.world, w) };
        showGoal();
      } else if (ui.mode === 'box') {
        await ui.api.dropBox(p.world.x, p.world.y, 0.6);
        toast(`a hidden box at (${fmt(p.world.x)}, ${fmt(p.world.y)}): the vehicles have to find it`, 'info');
        addEvent({ time: new Date().toISOString(), message: `box dropped at (${fmt(p.world.x)}, ${fmt(p.world.y)})` });
      } else if (ui.mode === 'walker') {
        const end = Math.hypot(w.x - p.world.x, w.y - p.world.y) < 0.5 ? { x: p.world.x + 3, y: p.world.y } : w;
        await ui.api.addWalker([[p.world.x, p.world.y], [end.x, end.y]]);
        toast('a person walks there and back: the vehicles have to find them', 'info');
        addEvent({ time: new Date().toISOString(), message: `person added at (${fmt(p.world.x)}, ${fmt(p.world.y)})` });
      }
    } catch (e) {
      showError(e);
    }
  });
  canvas.addEventListener('contextmenu', (ev) => ev.preventDefault());  // the right button pans too
  canvas.addEventListener('wheel', (ev) => {
    ev.preventDefault();
    const { sx, sy } = local(ev);
    ui.map.view.zoomAt(Math.exp(-ev.deltaY * 0.0015), sx, sy);
    ui.map.dirty = true;
  }, { passive: false });
}

// --- the stream ------------------------------------------------------------------------------

function setOnline(online, text) {
  ui.online = online;
  const s = $('conn-status');
  s.dataset.state = online ? 'live' : 'offline';
  s.textContent = text;
}

function startStream(key) {
  let wasOffline = false;
  ui.stream = new Stream(streamUrl(location, key), {
    onOpen: async () => {
      setOnline(true, 'live');
      if (wasOffline) {
        addEvent({ time: new Date().toISOString(), message: 'connection to agvd back: fresh snapshots' });
        try {
          await refreshAll();
        } catch (e) {
          showError(e);
        }
      }
      wasOffline = false;
    },
    onClose: (reason) => {
      if (!wasOffline) addEvent({ time: new Date().toISOString(), message: `connection to agvd lost (${reason}); reconnecting`, level: 'alarm' });
      wasOffline = true;
      setOnline(false, 'offline — reconnecting…');
    },
    onError: (text) => showError(new Error(`stream: ${text}`)),
    onGap: (topic) => {
      if (topic === 'grid' || topic === 'missions' || topic === 'paths') ui.stream.snapshot([topic]);
    },
    onGrid: (frame) => ui.map.applyGrid(frame),
    onMessage: (msg) => {
      switch (msg.topic) {
        case 'vehicles':
          setVehicles(msg.data);
          break;
        case 'paths':
          for (const p of msg.data) ui.map.setPath(p.vehicleId, p.path);
          break;
        case 'scans':
          for (const s of msg.data) ui.map.setScan(s.vehicleId, s.points);
          break;
        case 'grid':
          if (msg.type === 'snapshot') ui.map.setGeometry(msg.data);
          break;
        case 'missions':
          if (msg.type === 'event') {
            const { mission, event } = msg.data;
            addEvent({ time: event.time, message: `mission ${mission.id}: ${event.state}${event.reason ? ` — ${event.reason}` : ''}` });
            if (event.state === 'active' && mission.vehicleId) ui.map.clearTrail(mission.vehicleId);
          }
          missionsChanged();
          break;
        case 'events':
          if (msg.type === 'alarm') {
            addEvent({ ...msg.data, level: 'alarm' });
            raiseAlarm(msg.data.message);
          }
          break;
        default:
          break;
      }
    },
  });
  ui.stream.start();
}

$('alarm-banner').addEventListener('click', () => {
  ui.alarms = 0;
  $('alarm-banner').hidden = true;
});

// --- start -----------------------------------------------------------------------------------

const saved = sessionStorage.getItem(KEY_STORAGE);
if (saved) {
  signIn(saved).catch((e) => {
    sessionStorage.removeItem(KEY_STORAGE);
    $('signin-error').textContent = e instanceof ApiError ? e.describe() : String(e.message || e);
  });
}

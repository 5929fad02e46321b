// The operator panel: rig processes (RIG_STATUS), channel rates, task state, trial controls.
import { el } from './dom.js';

const STATES = ['stopped', 'starting', 'running', 'exited', 'failed', 'stopping'];
const TRIAL_EVENTS = { 1: 'started', 2: 'stopped', 3: 'aborted', 4: 'questionnaire' };
// the trial form's presets per rig kind (what the scene shows): a study of that rig
const TRIAL_PRESETS = {
  compliance: { study: 'compliance', task: 'sweep-0', condition: 'view=detailed' },   // the scene's trial names
  spray: { study: 'spray-assistance', task: 'round0', condition: 'mode=manual' },
  drawing: { study: 'drawing-control', task: 'atropa', condition: 'vis=vector,control=robot' },
};

// A process that has exited with code 0 ended as it should (a one-shot command such
// as viewer-scene); only a non-zero exit or a failure is an error.
export function statusClass(m) {
  const name = STATES[m.state] ?? String(m.state);
  if (name === 'exited') return m.exit === 0 ? 'st-done' : 'st-exited-error';
  return `st-${name}`;
}
export function statusText(m) {
  const name = STATES[m.state] ?? String(m.state);
  if (name === 'exited') return m.exit === 0 ? 'done' : `exited (${m.exit})`;
  return name;
}

export class Panel {
  constructor(root, actions) {
    this.root = root;
    this.actions = actions;
    const sec = (title, body) => el('section', {}, el('h2', {}, title), body);
    this.conn = el('span', { id: 'conn', class: 'bad' }, 'connecting');
    this.fps = el('span', { id: 'fps' }, '');
    this.viewBtns = {
      lines: el('button', { id: 'view-lines', on: { click: () => actions.setDrawingView('lines') } }, 'vector lines'),
      heatmap: el('button', { id: 'view-heatmap', on: { click: () => actions.setDrawingView('heatmap') } }, 'heatmap'),
    };
    this.task = el('div', { id: 'task' }, '');
    this.align = el('div', { id: 'align' }, 'alignment: none');
    this.ik = el('div', { id: 'ik' }, '');
    this.trial = el('div', { id: 'trial' }, 'no trial');
    this.procs = el('tbody', { id: 'procs' });
    this.rates = el('tbody', { id: 'rates' });
    this.msg = el('div', { id: 'msg' }, '');
    const input = (id, label, value, type = 'text') =>
      el('label', {}, label, el('input', { id, value, type, size: type === 'number' ? 4 : 10 }));
    this.form = el('div', { id: 'trial-form' },
      input('f-study', 'study ', ''), input('f-participant', ' participant ', '0', 'number'),
      input('f-trial', ' trial ', '0', 'number'), el('br'),
      input('f-task', 'task ', ''), input('f-condition', ' condition ', ''), el('br'),
      el('button', { id: 'trial-start', on: { click: () => this._send('start') } }, 'start trial'),
      el('button', { id: 'trial-stop', on: { click: () => this._send('stop') } }, 'stop trial'),
      el('button', { id: 'trial-abort', on: { click: () => this._send('abort') } }, 'abort'));
    this.controlNote = el('div', { id: 'control-note' }, '');
    root.append(
      el('header', {}, el('b', {}, 'hhr viewer '), this.conn, ' ', this.fps,
        el('button', { id: 'fit', on: { click: () => actions.fit() } }, 'fit')),
      this.drawingSec = sec('drawing view', el('div', {}, this.viewBtns.lines, this.viewBtns.heatmap)),
      sec('task', el('div', {}, this.task, this.align, this.ik)),
      sec('trial', el('div', {}, this.trial, this.form, this.controlNote, this.msg)),
      sec('processes', el('table', {}, el('thead', {}, el('tr', {}, el('th', {}, 'process'), el('th', {}, 'state'),
        el('th', {}, 'cpu %'), el('th', {}, 'message'))), this.procs)),
      sec('channels (Hz)', el('table', {}, this.rates)));
    this.setControl(false);
  }

  // What the scene is (spray target, drawing task, compliance sweeps): only that rig's controls
  setRigKind(kind) {
    this.drawingSec.hidden = kind !== 'drawing';
    this.drawingSec.id = 'drawing-view';
    const p = TRIAL_PRESETS[kind];
    if (p) {
      for (const [k, v] of Object.entries(p)) {
        const input = this.form.querySelector(`#f-${k}`);
        if (input && !input.value) input.value = v;
      }
    }
  }

  _send(event) {
    const v = (id) => document.getElementById(id).value;
    const ok = this.actions.sendControl({ event, study: v('f-study'), participant: parseInt(v('f-participant'), 10) || 0,
      trial: parseInt(v('f-trial'), 10) || 0, task: v('f-task'), condition: v('f-condition'), detail: 'from the viewer' });
    if (!ok) this.say('not connected');
  }

  say(text) { this.msg.textContent = text; }
  setConnected(ok) { this.conn.textContent = ok ? 'connected' : 'disconnected'; this.conn.className = ok ? 'ok' : 'bad'; }
  setFps(f) { this.fps.textContent = `${f.toFixed(0)} fps`; }
  setControl(on) {
    for (const b of this.form.querySelectorAll('button')) b.disabled = !on;
    this.controlNote.textContent = on ? '' : 'read-only: open the control URL (with ?token=) to run trials';
  }
  setDrawingView(v) { for (const [k, b] of Object.entries(this.viewBtns)) b.classList.toggle('active', k === v); }
  setLines(nd, n) { this.task.textContent = `lines drawn ${nd} / ${n}`; }
  setPaint(m) {
    this.task.textContent = `coverage ${(100 * m.coverage).toFixed(1)} %, overspray ${(100 * m.overspray).toFixed(1)} %, score ${m.score.toFixed(3)}`;
  }
  setJoints(j) {
    const st = ['ok', 'holding: no target', 'holding: state stale', 'holding: target invalid'][j.status] ?? j.status;
    this.ik.textContent = `IK: ${j.reachable ? 'reachable' : `clamped ${(1000 * (j.clamp ?? 0)).toFixed(0)} mm`}, ${st}`;
  }
  setAlignment(a) {
    const names = ['none', 'calibrating', 'aligned'];
    this.align.textContent = `alignment: ${names[a.status] ?? a.status}` +
      (a.rp !== null && a.status > 0 ? ` (residual ${(1000 * a.rp).toFixed(1)} mm, ${a.n} samples)` : '');
  }
  setTrial(m, view) {
    this.trial.textContent = `${m.study} p${m.participant} trial ${m.trial} ${m.task} [${m.condition}] ` +
      `${TRIAL_EVENTS[m.event] ?? m.event}${view ? `, ${view} view` : ''}`;
  }
  setStatus(map) {
    const rows = [...map.values()].sort((a, b) => (a.proc < b.proc ? -1 : 1)).map((m) =>
      el('tr', { class: statusClass(m) }, el('td', {}, m.proc + (m.rep === 'runner' ? ' (runner)' : '')),
        el('td', {}, statusText(m)), el('td', {}, m.cpu === null ? '' : m.cpu.toFixed(0)),
        el('td', {}, m.msg)));
    this.procs.replaceChildren(...rows);
  }
  setRates(hz, clients) {
    const rows = Object.entries(hz).map(([ch, r]) => el('tr', {}, el('td', {}, ch), el('td', {}, r.toFixed(1))));
    rows.push(el('tr', {}, el('td', {}, 'browsers'), el('td', {}, String(clients))));
    this.rates.replaceChildren(...rows);
  }
}

// Questionnaire forms (issue 10): NASA-TLX after a trial, the Likert survey at the end.
// hhr-viewer sends {t: "form", fid, kind, ...} when `hhr study run --answers viewer`
// asks (py_modules/hhr/viewer/questionnaire.py); a page holding the token shows it and
// sends {t: "answer", fid, answer} back; the server checks it with the study's validators.
import { el } from './dom.js';

const LIKERT = ['Strongly disagree', 'Disagree', 'Neutral', 'Agree', 'Strongly agree'];

export class FormView {
  constructor(parent, send) {
    this.parent = parent;
    this.send = send;          // (message) -> bool
    this.form = null;          // the open form, or null
    this.node = null;
    this.control = false;
    this.submitted = 0;        // answers sent (tests read it through hhrViewerState.form)
    this.lastError = null;
  }

  setControl(on) { this.control = on; if (this.form) this._show(); }

  apply(m) {
    if (m.done) {
      if (this.form && this.form.fid === m.fid) this.close();
      return;
    }
    this.form = m;
    this.lastError = null;
    this._show();
  }

  close() {
    this.form = null;
    if (this.node) this.node.remove();
    this.node = null;
  }

  // the server's reply to our answer
  answered(fid) { if (this.form && this.form.fid === fid) this.close(); }
  refused(fid, text) {
    if (!this.form || this.form.fid !== fid) return;
    this.lastError = text;
    this._say(`not stored: ${text}`);
  }

  get state() {
    return this.form ? { fid: this.form.fid, kind: this.form.kind, trial: this.form.trial, shown: !!this.node,
                         error: this.lastError, submitted: this.submitted } : null;
  }

  _say(text) { const m = this.node?.querySelector('#q-msg'); if (m) m.textContent = text; }

  _show() {
    if (this.node) this.node.remove();
    const f = this.form;
    const head = el('h1', {}, f.kind === 'tlx' ? 'Workload (NASA-TLX)' : 'Questionnaire');
    const about = el('p', { class: 'q-about' },
      `${f.study}${f.trial >= 0 ? `, trial ${f.trial}` : ''}${f.task ? `, task ${f.task}` : ''}` +
      `${f.condition ? ` (${f.condition})` : ''}`);
    if (!this.control) {
      // read-only pages only say that a form is open
      this.node = el('div', { id: 'questionnaire', class: 'q-note' }, about,
        el('p', {}, 'A questionnaire is open: answer it in the page opened with the control URL (?token=).'));
      this.parent.append(this.node);
      return;
    }
    const body = f.kind === 'tlx' ? this._tlx(f) : this._survey(f);
    this.node = el('div', { id: 'questionnaire' },
      el('form', { id: 'q-form', on: { submit: (ev) => { ev.preventDefault(); this._submit(); } } },
        head, about, ...body,
        el('div', { class: 'q-foot' }, el('button', { id: 'q-submit', type: 'submit' }, 'submit'),
          el('span', { id: 'q-msg' }, ''))));
    this.parent.append(this.node);
  }

  _tlx(f) {
    const rows = f.scales.map((s) => {
      const out = el('output', { id: `q-${s.id}-value` }, '–');
      const input = el('input', { id: `q-${s.id}`, name: s.id, type: 'range', min: '0', max: '100', step: '5',
        value: '50', class: 'unset',
        on: { input: (ev) => { ev.target.classList.remove('unset'); out.textContent = ev.target.value; } } });
      return el('div', { class: 'q-scale' }, el('b', {}, s.title), el('div', { class: 'q-text' }, s.question),
        el('div', { class: 'q-range' }, el('span', {}, 'very low'), input, el('span', {}, 'very high'), out));
    });
    const titles = Object.fromEntries(f.scales.map((s) => [s.id, s.title]));
    const pairs = f.pairs.map(([a, b]) => {
      const name = `pair-${a}-${b}`;
      const opt = (v) => el('label', {}, el('input', { type: 'radio', name, value: v, id: `q-${a}-${b}-${v}` }), ` ${titles[v]}`);
      return el('div', { class: 'q-pair' }, opt(a), el('span', { class: 'q-or' }, 'or'), opt(b));
    });
    return [el('h2', {}, 'Rate each scale'), ...rows,
      el('h2', {}, 'Which contributed more to the workload of this task?'), ...pairs];
  }

  _survey(f) {
    return f.items.map((it) => {
      const opts = it.kind === 'likert'
        ? LIKERT.map((label, k) => [String(k + 1), `${k + 1} ${label}`])
        : it.options.map((o) => [o, o]);
      return el('div', { class: 'q-item' }, el('div', { class: 'q-text' }, it.text),
        el('div', { class: 'q-choices' }, ...opts.map(([v, label]) =>
          el('label', {}, el('input', { type: 'radio', name: `item-${it.id}`, value: v, id: `q-${it.id}-${v}` }),
            ` ${label}`))));
    });
  }

  _submit() {
    const f = this.form, q = (sel) => this.node.querySelector(sel);
    let answer, missing = [];
    if (f.kind === 'tlx') {
      const ratings = {}, comparisons = {};
      for (const s of f.scales) {
        const input = q(`#q-${s.id}`);
        if (input.classList.contains('unset')) missing.push(s.title);
        ratings[s.id] = parseInt(input.value, 10);
      }
      const titles = Object.fromEntries(f.scales.map((s) => [s.id, s.title]));
      for (const [a, b] of f.pairs) {
        const c = q(`input[name="pair-${a}-${b}"]:checked`);
        if (!c) missing.push(`${titles[a]} or ${titles[b]}`); else comparisons[`${a}/${b}`] = c.value;
      }
      answer = { ratings, comparisons };
    } else {
      answer = {};
      for (const it of f.items) {
        const c = q(`input[name="item-${it.id}"]:checked`);
        if (!c) missing.push(it.id);
        else answer[it.id] = it.kind === 'likert' ? parseInt(c.value, 10) : c.value;
      }
    }
    if (missing.length) { this._say(`please answer: ${missing.join(', ')}`); return; }
    if (!this.send({ t: 'answer', fid: f.fid, answer })) { this._say('not connected'); return; }
    this.submitted++;
    this._say('sent');
  }
}

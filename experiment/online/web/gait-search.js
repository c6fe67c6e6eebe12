/* The gait search task as jsPsych 8 plugins: the trial and the text screens around it. Everything
 * the task is (its sequence, phases, holds, commit, Escape rule, feedback marks, geometry, colours,
 * sizes and strings) comes from study.json's "task" (experiment/task.py, the definition run_session
 * executes): this file only draws and times it in a browser, holds locked to requestAnimationFrame,
 * the onset taken from the frame's timestamp and RTs from the events' timestamps (both on the
 * performance.now() clock).
 *
 * Shared state (the study, the clips, the calibration, the scripted participant) lives in
 * window.gait, set up by experiment.js.
 */
/* global jsPsychModule */
"use strict";

const gait = (window.gait = window.gait || {});

/* ------------------------------------------------------------------ drawing */

gait.canvas = function () {
  if (!gait._canvas) {
    const c = document.createElement("canvas");
    c.id = "gait-canvas";
    c.style.position = "fixed";
    c.style.left = "0";
    c.style.top = "0";
    c.style.width = "100vw";
    c.style.height = "100vh";
    gait._canvas = c;
  }
  const c = gait._canvas;
  const dpr = window.devicePixelRatio || 1;
  const w = Math.round(window.innerWidth * dpr), h = Math.round(window.innerHeight * dpr);
  if (c.width !== w || c.height !== h) {
    c.width = w;
    c.height = h;
  }
  const ctx = c.getContext("2d");
  ctx.setTransform(dpr, 0, 0, dpr, 0, 0); // draw in CSS pixels
  return { canvas: c, ctx: ctx, width: window.innerWidth, height: window.innerHeight };
};

function rgb(c, alpha) {
  return `rgba(${Math.round(255 * c[0])},${Math.round(255 * c[1])},${Math.round(255 * c[2])},${alpha ?? 1})`;
}

gait.clear = function (ctx, w, h) {
  ctx.fillStyle = rgb(gait.study.display.background);
  ctx.fillRect(0, 0, w, h);
};

/** Pixels per degree at the screen centre: one degree spans 2 d tan(0.5 deg) cm at distance d. */
gait.ppd = function () {
  const d = gait.study.monitor.viewing_distance_cm;
  return 2 * d * Math.tan((0.5 * Math.PI) / 180) * gait.pxPerCm;
};

/** The task's search display geometry (degrees) in CSS pixels of a w x h window. */
gait.layout = function (w, h) {
  const geo = gait.study.task.layout, fit = gait.study.task.look.fit, ppd = gait.ppd();
  const scale = Math.min(1, (fit * w) / (geo.extent[0] * ppd), (fit * h) / (geo.extent[1] * ppd));
  const k = ppd * scale;
  return {
    ppd: ppd, scale: scale, middle: [w / 2, h / 2], cell: [geo.cell[0] * k, geo.cell[1] * k],
    figurePx: gait.study.display.figure_height_deg * k,
    centres: geo.centres.map(([x, y]) => [x * k + w / 2, y * k + h / 2]),
  };
};

/** The position whose box (its outline's outer edge) holds (x, y), edges included, or null: the
 * space between two boxes belongs to neither (experiment/task.py, as experiment/layout.py's hit). */
function hit(lay, x, y) {
  const inset = gait.study.task.look.box_line_px / 2;
  for (let k = 0; k < lay.centres.length; k++) {
    const [cx, cy] = lay.centres[k];
    if (Math.abs(cx - x) <= lay.cell[0] / 2 - inset && Math.abs(cy - y) <= lay.cell[1] / 2 - inset) return k;
  }
  return null;
}

/** Frame of a clip `elapsed` seconds into its loop from start phase `phase` (as experiment/figure_bank.py). */
function frameOf(clip, elapsed, phase) {
  const n = clip.frames;
  return (((Math.floor(elapsed * gait.study.display_rate + phase * n)) % n) + n) % n;
}

gait.drawFigure = function (ctx, key, centre, elapsed, phase, lay) {
  const clip = gait.clips[key];
  const f = frameOf(clip, elapsed, phase);
  const P = clip.points, data = clip.data, base = f * P * 2, s = lay.figurePx;
  const d = gait.study.display;
  ctx.strokeStyle = rgb(d.figure_colour);
  ctx.fillStyle = rgb(d.figure_colour);
  ctx.lineCap = "round";
  ctx.lineWidth = Math.max(gait.study.task.look.bone_min_px, d.bone_width_deg * lay.ppd * lay.scale);
  ctx.beginPath();
  for (const [p, c] of gait.study.bones) {
    ctx.moveTo(centre[0] + data[base + 2 * p] * s, centre[1] + data[base + 2 * p + 1] * s);
    ctx.lineTo(centre[0] + data[base + 2 * c] * s, centre[1] + data[base + 2 * c + 1] * s);
  }
  ctx.stroke();
  const r = (d.joint_size_deg * lay.ppd * lay.scale) / 2;
  if (r > 0) {
    ctx.beginPath();
    for (let p = 0; p < P; p++) {
      const x = centre[0] + data[base + 2 * p] * s, y = centre[1] + data[base + 2 * p + 1] * s;
      ctx.moveTo(x + r, y);
      ctx.arc(x, y, r, 0, 2 * Math.PI);
    }
    ctx.fill();
  }
};

/** A box outline `width` px wide inside the cell around `centre` (as experiment/gl_renderer.py's box_segments). */
function drawBox(ctx, centre, cell, width, colour) {
  ctx.strokeStyle = rgb(colour);
  ctx.lineWidth = width;
  ctx.strokeRect(centre[0] - cell[0] / 2 + width, centre[1] - cell[1] / 2 + width, cell[0] - 2 * width, cell[1] - 2 * width);
}

/** Text centred on (x, y), lines as experiment/text.py spaces them; px: the text height. */
gait.drawText = function (ctx, text, x, y, px, colour) {
  const look = gait.study.task.look;
  ctx.fillStyle = rgb(colour || gait.study.display.figure_colour);
  ctx.font = `${px}px sans-serif`;
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  const lines = text.split("\n"), step = px * (1.15 + look.line_spacing);
  lines.forEach((line, k) => ctx.fillText(line, x, y + (k - (lines.length - 1) / 2) * step));
};

/** The text height of the session's screens (as experiment/session.py computes it). */
gait.textPx = function (lay) {
  const look = gait.study.task.look;
  return Math.max(look.text_min_px, Math.round(look.text_deg * lay.ppd * lay.scale));
};

/** A text screen of the task: the string `key` in the middle. */
gait.drawScreen = function (key) {
  const { ctx, width, height } = gait.canvas();
  const lay = gait.layout(width, height);
  gait.clear(ctx, width, height);
  gait.drawText(ctx, gait.study.task.strings[key] ?? key, width / 2, height / 2, gait.textPx(lay));
};

/** The task's screens and phases as they begin: for the scripted participants and the test driver. */
gait.events = null; // a list when a driver reads them (autopilot=replay)
gait.emit = function (name, spec, t, lay) {
  if (gait.autopilot) gait.autopilot.phase(name, spec, t, lay);
  if (gait.events) {
    gait.events.push({ name: name, trial: spec ? spec.trial : null, target_position: spec ? spec.target_position : null,
      centres: lay ? lay.centres : null, t: t });
  }
};

/* ------------------------------------------------------------------ frames and input */

/** Resolves with the timestamp of the next animation frame (ms, performance.now() clock). */
gait.frame = () => new Promise((resolve) => requestAnimationFrame(resolve));

/** The task's key names as KeyboardEvent.key gives them (lower case). */
const KEY_NAMES = { space: " ", escape: "escape", y: "y", n: "n" };
const key = (name) => KEY_NAMES[name] ?? name;

/** Keys pressed since the last call (lower case names), from one listener for the whole page. */
gait.keys = [];
window.addEventListener("keydown", (e) => {
  gait.keys.push({ key: e.key.toLowerCase(), t: e.timeStamp });
  if ([" ", "escape"].includes(e.key.toLowerCase())) e.preventDefault();
  if (e.key === " ") askFullscreen();
});

/* ------------------------------------------------------------------ full screen */

// The page asks for full screen at each SPACE the participant presses to go on (the calibration's,
// a text screen's, the display message's): a browser grants it only inside a key press or click.
// A trial begun in full screen watches it; a browser that refuses it leaves the session in its
// window. Each change is recorded as it happens (gait.onFullscreen), from the first one on.
gait.fullscreen = { wanted: false, refused: false };
function askFullscreen() {
  const el = document.documentElement, fs = gait.fullscreen;
  if (!fs.wanted || fs.refused || document.fullscreenElement || !el.requestFullscreen) return;
  el.requestFullscreen().catch((err) => {
    fs.refused = true;
    if (gait.onFullscreen) gait.onFullscreen(false, String(err && err.message || err));
  });
}
document.addEventListener("fullscreenchange", () => {
  if (gait.onFullscreen) gait.onFullscreen(!!document.fullscreenElement, null);
});
/** Resolves once a full-screen request just made is granted or refused (or after `ms`). */
gait.fullscreenSettled = async function (ms = 1000) {
  const until = performance.now() + ms;
  while (gait.fullscreen.wanted && !gait.fullscreen.refused && !document.fullscreenElement && performance.now() < until) {
    await gait.frame();
  }
};
gait.takeKeys = function () {
  const out = gait.keys.map((k) => k.key);
  gait.keys = [];
  return out;
};

/** Presses of the primary button since the last call: {x, y (CSS px), t (ms, event timestamp)}. */
gait.clicks = [];
window.addEventListener("pointerdown", (e) => {
  if (e.button === 0) gait.clicks.push({ x: e.clientX, y: e.clientY, t: e.timeStamp });
});

/* ------------------------------------------------------------------ plugins */

const { ParameterType } = jsPsychModule;

class Quit extends Error {}
class GoOn extends Error {}
/** The display changed during a trial (kinds: what changed); the trial is shown again. */
class Disturbed extends GoOn {
  constructor(kinds) {
    super(kinds.join(", "));
    this.kinds = kinds;
  }
}

/* ------------------------------------------------------------------ the display, watched */

// What changed the display since a trial began: a resize, a zoom (the device pixel ratio the page
// was calibrated at), leaving full screen or a hidden tab. The figures' size in degrees holds only
// on the display the session was calibrated for, so a trial it happens in is paused until the
// display is back and shown again (its row says what disturbed it; each change is recorded).
gait.watch = { kinds: [], size: null, full: false };
gait.watchFrom = function () {
  gait.watch = { kinds: [], size: [window.innerWidth, window.innerHeight], full: !!document.fullscreenElement };
};
gait.watchOff = function () {
  gait.watch = { kinds: [], size: null, full: false };
};
function noteDisplay(kind) {
  if (gait.watch.size && !gait.watch.kinds.includes(kind)) gait.watch.kinds.push(kind);
}
const zoomed = () => gait.dpr !== undefined && Math.abs((window.devicePixelRatio || 1) - gait.dpr) > 1e-6;
window.addEventListener("resize", () => {
  const w = gait.watch;
  if (!w.size) return;
  if (zoomed()) noteDisplay("zoom");
  else if (window.innerWidth !== w.size[0] || window.innerHeight !== w.size[1]) noteDisplay("resize");
});
document.addEventListener("visibilitychange", () => {
  if (document.visibilityState === "hidden") noteDisplay("hidden");
});
document.addEventListener("fullscreenchange", () => {
  if (gait.watch.full && !document.fullscreenElement) noteDisplay("fullscreen");
});

/** The display is as calibrated: visible, at the calibrated zoom, the figures at full size, and in
 * full screen where `full` (the trial began in it). */
function displayBack(full) {
  return document.visibilityState === "visible" && !zoomed() &&
    gait.layout(window.innerWidth, window.innerHeight).scale >= 1 && (!full || !!document.fullscreenElement);
}

/** Where the display changed (or is not as calibrated when a trial begins): the task's message until
 * it is back, then the go-on screen until SPACE; the change is recorded; throws Disturbed. */
async function checkDisplay(spec) {
  const w = gait.watch;
  if (!w.size) return;
  if (zoomed()) noteDisplay("zoom");
  if (!w.kinds.length && !displayBack(w.full)) noteDisplay(zoomed() ? "zoom" : w.full && !document.fullscreenElement ? "fullscreen" : "resize");
  if (!w.kinds.length) return;
  const kinds = w.kinds.slice(), screens = gait.study.task.display_changed, began = w.full;
  const full = () => began && !gait.fullscreen.refused; // a browser that now refuses it: the window will do
  gait.watchOff();
  gait.clicks = [];
  gait.emit("display_changed", spec, performance.now(), null);
  if (gait.noteDisplay) await gait.noteDisplay(spec, kinds);
  let back = false;
  for (;;) {
    await gait.frame();
    if (!back && displayBack(full())) {
      back = true;
      gait.takeKeys();
      gait.emit(`screen:${screens.back}`, null, performance.now(), null);
    }
    // out of full screen and nothing else amiss: SPACE asks for it again
    const only = full() && !document.fullscreenElement && displayBack(false);
    gait.drawScreen(back ? screens.back : only ? screens.fullscreen : screens.restore);
    const keys = gait.takeKeys();
    if (back && !displayBack(full())) back = false;
    else if (back && keys.includes(key(gait.study.task.keys.go_on))) {
      gait.clicks = [];
      throw new Disturbed(kinds);
    }
  }
}

/** The task's Escape rule: ask until Y (Quit) or N (GoOn). */
async function checkEscape(keys) {
  const esc = gait.study.task.escape;
  if (!keys.includes(key(esc.key))) return;
  gait.clicks = [];
  gait.emit("confirm", null, performance.now(), null);
  for (;;) {
    await gait.frame();
    gait.drawScreen(esc.ask);
    const k = gait.takeKeys();
    if (k.includes(key(esc.yes))) throw new Quit();
    if (k.includes(key(esc.no))) throw new GoOn();
  }
}

class GaitScreenPlugin {
  constructor(jsPsych) {
    this.jsPsych = jsPsych;
  }

  async trial(display, trial) {
    display.appendChild(gait.canvas().canvas);
    const started = performance.now();
    gait.emit(`screen:${trial.screen}`, null, started, null);
    for (;;) {
      const t = await gait.frame();
      gait.drawScreen(trial.screen);
      const keys = gait.takeKeys();
      try {
        await checkEscape(keys);
      } catch (e) {
        if (e instanceof Quit) return { screen: trial.screen, quit: true };
        continue;
      }
      if (keys.includes(key(gait.study.task.keys.go_on)) ||
          (trial.timeout_s && t - started >= (1000 * trial.timeout_s) / gait.speed)) {
        return { screen: trial.screen, quit: false };
      }
    }
  }
}
GaitScreenPlugin.info = {
  name: "gait-screen",
  version: "2.0.0",
  parameters: {
    screen: { type: ParameterType.STRING, default: "instructions" },
    timeout_s: { type: ParameterType.FLOAT, default: null },
  },
  data: { screen: { type: ParameterType.STRING }, quit: { type: ParameterType.BOOL } },
};

/** A mark of a click or of the feedback: the position's box in the kind's colour, its word (if the kind
 * has one) under the box. */
function drawMark(ctx, lay, pos, kind) {
  const look = gait.study.task.look, colour = look.colours[kind], c = lay.centres[pos], px = gait.textPx(lay);
  drawBox(ctx, c, lay.cell, look.mark_line_px, colour);
  if (gait.study.task.strings[kind] === undefined) return;
  gait.drawText(ctx, gait.study.task.strings[kind], c[0], c[1] + lay.cell[1] / 2 - look.word_gap * px, px, colour);
}

class GaitSearchPlugin {
  constructor(jsPsych) {
    this.jsPsych = jsPsych;
  }

  /** One trial; `commit(record)` is called with its row at the task's commit, before what follows. */
  async trial(display, trial) {
    display.appendChild(gait.canvas().canvas);
    // shown before by an earlier page load that ended inside it (a reload): the row counts it
    let interruptions = trial.shown_before || 0, committed = false;
    const disturbances = [];
    if (trial.begin) trial.begin();
    for (;;) {
      try {
        gait.watchFrom();
        await checkDisplay(trial.spec);
        await this.run(trial.spec, interruptions, disturbances, (rec) => {
          committed = true;
          trial.commit(rec);
        });
        gait.watchOff();
        return { quit: false };
      } catch (e) {
        gait.watchOff();
        if (e instanceof Quit) return { quit: true };
        if (!(e instanceof GoOn)) throw e;
        if (committed) return { quit: false }; // after the commit: on to the next trial
        interruptions += 1;
        if (e instanceof Disturbed) disturbances.push(...e.kinds);
      }
    }
  }

  /** Show draw(ctx, elapsed s, layout) until `seconds` (divided by speed) have passed, frame-locked. */
  async hold(seconds, draw, intervals) {
    let start = null, last = null;
    const period = 1000 / gait.refreshHz;
    for (;;) {
      const t = await gait.frame();
      if (start === null) start = t;
      const { ctx, width, height } = gait.canvas();
      gait.clear(ctx, width, height);
      draw(ctx, (t - start) / 1000, gait.layout(width, height));
      if (intervals && last !== null) intervals.push(t - last);
      last = t;
      await checkEscape(gait.takeKeys());
      await checkDisplay(this.spec);
      // the next frame would start the next display: this one was the hold's last
      if (t + period - start >= (1000 * seconds) / gait.speed - period / 2) return;
    }
  }

  async run(spec, interruptions, disturbances, commit) {
    this.spec = spec;
    const task = gait.study.task, look = task.look, tr = gait.study.trial, d = gait.study.display;
    const intervals = [];
    const boxColour = d.figure_colour.map((c, k) => look.box_figure_share * c + (1 - look.box_figure_share) * d.background[k]);
    const keys = spec.clips.search, alone = spec.clips.alone; // named by the export (study.json's clip index)
    const figures = (ctx, t, lay) => {
      if (d.boxes) for (const c of lay.centres) drawBox(ctx, c, lay.cell, look.box_line_px, boxColour);
      keys.forEach((k, i) => gait.drawFigure(ctx, k, lay.centres[i], t, spec.phases[i], lay));
    };
    const draws = {
      cross: (ctx, t, lay) => {
        const [x, y] = lay.middle, px = lay.ppd * lay.scale, arm = look.cross_arm_deg * px;
        ctx.strokeStyle = rgb(d.figure_colour);
        ctx.lineWidth = Math.max(look.cross_line_min_px, look.cross_line_deg * px);
        ctx.beginPath();
        ctx.moveTo(x - arm, y);
        ctx.lineTo(x + arm, y);
        ctx.moveTo(x, y - arm);
        ctx.lineTo(x, y + arm);
        ctx.stroke();
      },
      target: (ctx, t, lay) => gait.drawFigure(ctx, alone, lay.middle, t, spec.target_phase, lay),
      nothing: () => {},
    };
    let found = null;
    for (const phase of task.phases) {
      if (phase.when && !tr[phase.when]) continue;
      if (phase.name === "search") {
        found = await this.search(spec, figures, intervals);
      } else {
        const s = found;
        const draw = phase.draw === "search" // the feedback: the figures walk on, the answer marked
          ? (ctx, t, lay) => {
            figures(ctx, s.elapsed + t, lay);
            for (const [pos, kind] of s.marks) drawMark(ctx, lay, pos, kind);
          }
          : draws[phase.draw];
        gait.emit(phase.name, spec, performance.now(), gait.layout(window.innerWidth, window.innerHeight));
        await this.hold(tr[phase.hold], draw, found === null ? intervals : null);
      }
      if (phase.name === task.commit) commit(this.row(spec, found, intervals, interruptions, disturbances));
    }
  }

  /** The search display until the answer or the timeout: {clicks, rt, timedOut, onset, elapsed, marks}. */
  async search(spec, figures, intervals) {
    const tr = gait.study.trial;
    const s = { clicks: [], rt: null, timedOut: false, onset: null, elapsed: 0, marks: [] };
    const mark = gait.study.task.click_mark, markMs = mark ? (1000 * mark.s) / gait.speed : null;
    let last = null;
    gait.clicks = [];
    while (s.rt === null) {
      const t = await gait.frame();
      const c = gait.canvas();
      const lay = gait.layout(c.width, c.height);
      gait.clear(c.ctx, c.width, c.height);
      s.elapsed = s.onset === null ? 0 : (t - s.onset) / 1000;
      figures(c.ctx, s.elapsed, lay);
      for (const [pos, kind, until] of s.marks) if (t < until) drawMark(c.ctx, lay, pos, kind);
      if (s.onset === null) {
        s.onset = t; // the timestamp of the frame that first shows the search display
        gait.current = { spec: spec, onset: t, layout: lay };
        gait.emit("search", spec, t, lay);
      } else {
        intervals.push(t - last);
      }
      last = t;
      await checkEscape(gait.takeKeys());
      await checkDisplay(spec);
      for (const click of gait.clicks.splice(0)) {
        if (s.rt !== null || click.t < s.onset) continue; // a click before the display is not an answer
        const pos = hit(lay, click.x, click.y);
        s.clicks.push([(click.t - s.onset) / 1000, pos]);
        if (pos === spec.target_position || (tr.response === "single_choice" && pos !== null)) {
          s.rt = (click.t - s.onset) / 1000;
        } else if (pos !== null && mark) {
          s.marks.push([pos, mark.kind, click.t + markMs]);
        }
      }
      if (s.rt === null && tr.search_timeout_s > 0 && t - s.onset >= (1000 * tr.search_timeout_s) / gait.speed) {
        s.timedOut = true;
        break;
      }
    }
    gait.current = null;
    const answer = s.rt !== null ? s.clicks[s.clicks.length - 1][1] : null;
    s.marks = answer !== null ? [[answer, answer === spec.target_position ? "right" : "wrong"]]
      : [[spec.target_position, "reveal"]];
    return s;
  }

  /** The trial's record (core/trial_schema.py's row) and its frame intervals. */
  row(spec, s, intervals, interruptions, disturbances) {
    const tr = gait.study.trial, period = 1000 / gait.refreshHz;
    const answered = s.clicks.filter((c) => c[1] !== null);
    const correct = answered.length > 0 && answered[0][1] === spec.target_position &&
      (tr.response === "until_correct" || s.rt !== null);
    return {
      row: {
        trial: spec.trial, block: spec.block, practice: spec.practice, target: spec.target, m: spec.m,
        achieved_m: spec.achieved_m === undefined ? null : spec.achieved_m, distractors: spec.distractors, positions: spec.positions, target_position: spec.target_position,
        rt: s.rt === null ? null : s.rt * gait.speed, correct: correct, n_clicks: s.clicks.length,
        clicks: s.clicks.map(([t, p]) => [Math.round(t * gait.speed * 1e6) / 1e6, p]),
        onset_time: s.onset / 1000, speed: gait.speed,
        dropped_frames: intervals.filter((v) => v > gait.study.task.look.dropped_frame_periods * period).length,
        max_frame_interval_ms: intervals.length ? Math.max(...intervals) : 0,
        timed_out: s.timedOut, interruptions: interruptions, disturbances: disturbances.slice(),
        click_clock: "browser-event", frame_timing: "raf",
        simulated: !!gait.simulated,
        ...levelChoice(spec.choice),
      },
      frame_intervals_ms: intervals.map((v) => Math.round(v * 1000) / 1000),
    };
  }
}
GaitSearchPlugin.info = {
  name: "gait-search",
  version: "2.0.0",
  parameters: {
    spec: { type: ParameterType.OBJECT, default: undefined },
    commit: { type: ParameterType.FUNCTION, default: undefined },
    shown_before: { type: ParameterType.INT, default: 0 },
    begin: { type: ParameterType.FUNCTION, default: null },
  },
  data: { quit: { type: ParameterType.BOOL } },
};

/** The adaptive columns of a trial whose level the page chose (core/trial_schema.py's _level_choice). */
function levelChoice(c) {
  if (!c) return {};
  return { level_rule: c.rule, lowest_median: c.lowest_median, lowest_lo: c.lowest_lo, lowest_hi: c.lowest_hi,
    lowest_at_edge: c.lowest_at_edge, level_criterion: c.criterion };
}

/** The screen between consecutive trials a and b by the task's sequence rules, or null. */
gait.between = function (a, b) {
  for (const rule of gait.study.task.sequence.between) {
    const x = a[rule.field], y = b[rule.field];
    if (x !== y && (!("from" in rule) || (x === rule.from && y === rule.to))) return rule.screen;
  }
  return null;
};

window.jsPsychGaitScreen = GaitScreenPlugin;
window.jsPsychGaitSearch = GaitSearchPlugin;

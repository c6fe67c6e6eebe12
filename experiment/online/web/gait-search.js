/* The gait search task as jsPsych 8 plugins: the trial (fixation, the target alone, the search
 * display until the target is clicked) and the screens around it (display check, card calibration,
 * text). The same task as run_session (experiment/session.py): sizes in degrees of visual angle,
 * the same projection and layout, holds locked to requestAnimationFrame, the onset taken from the
 * frame's timestamp and RTs from the events' timestamps (both on the performance.now() clock).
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

/** The search display's geometry in CSS pixels, as experiment/layout.py computes it. */
gait.layout = function (w, h) {
  const d = gait.study.display, n = gait.study.figures, ppd = gait.ppd();
  const cell = [d.cell_width_deg * ppd, d.cell_height_deg * ppd];
  let centres = [], extent;
  if (d.layout === "grid") {
    const cols = d.columns, rows = n / cols;
    for (let k = 0; k < n; k++) {
      centres.push([((k % cols) - (cols - 1) / 2) * cell[0], (Math.floor(k / cols) - (rows - 1) / 2) * cell[1]]);
    }
    extent = [cols * cell[0], rows * cell[1]];
  } else {
    const r = d.eccentricity_deg * ppd;
    for (let k = 0; k < n; k++) {
      const a = Math.PI / 2 + (2 * Math.PI * k) / n;
      centres.push([r * Math.cos(a), -r * Math.sin(a)]);
    }
    extent = [2 * r + cell[0], 2 * r + cell[1]];
  }
  const scale = Math.min(1, (0.98 * w) / extent[0], (0.98 * h) / extent[1]);
  return {
    ppd: ppd, scale: scale, middle: [w / 2, h / 2], cell: [cell[0] * scale, cell[1] * scale],
    figurePx: d.figure_height_deg * ppd * scale,
    centres: centres.map(([x, y]) => [x * scale + w / 2, y * scale + h / 2]),
  };
};

/** Frame of a clip `elapsed` seconds into its loop from start phase `phase` (as experiment/figures.py). */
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
  ctx.lineWidth = Math.max(1, d.bone_width_deg * lay.ppd * lay.scale);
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

gait.drawText = function (ctx, text, w, h, ppd) {
  const px = Math.max(14, Math.round(0.6 * ppd));
  ctx.fillStyle = rgb(gait.study.display.figure_colour);
  ctx.font = `${px}px sans-serif`;
  ctx.textAlign = "center";
  ctx.textBaseline = "middle";
  const lines = text.split("\n");
  lines.forEach((line, k) => ctx.fillText(line, w / 2, h / 2 + (k - (lines.length - 1) / 2) * px * 1.4));
};

/* ------------------------------------------------------------------ frames and input */

/** Resolves with the timestamp of the next animation frame (ms, performance.now() clock). */
gait.frame = () => new Promise((resolve) => requestAnimationFrame(resolve));

/** Keys pressed since the last call (lower case names), from one listener for the whole page. */
gait.keys = [];
window.addEventListener("keydown", (e) => {
  gait.keys.push({ key: e.key.toLowerCase(), t: e.timeStamp });
  if ([" ", "escape"].includes(e.key.toLowerCase())) e.preventDefault();
});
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
class Restart extends Error {}

/** Escape asks Y/N, as run_session: Y ends the session, N restarts the trial in progress. */
async function checkEscape(keys) {
  if (!keys.includes("escape")) return;
  const { ctx, width, height } = gait.canvas();
  for (;;) {
    await gait.frame();
    gait.clear(ctx, width, height);
    gait.drawText(ctx, gait.study.strings.confirm_quit, width, height, gait.ppd());
    const k = gait.takeKeys();
    if (k.includes("y")) throw new Quit();
    if (k.includes("n")) throw new Restart();
  }
}

class GaitScreenPlugin {
  constructor(jsPsych) {
    this.jsPsych = jsPsych;
  }

  async trial(display, trial) {
    display.appendChild(gait.canvas().canvas);
    const started = performance.now();
    if (gait.autopilot) gait.autopilot.pressSpaceIn(400);
    for (;;) {
      const t = await gait.frame();
      const { ctx, width, height } = gait.canvas();
      gait.clear(ctx, width, height);
      gait.drawText(ctx, gait.study.strings[trial.screen] ?? trial.screen, width, height, gait.ppd());
      const keys = gait.takeKeys();
      try {
        await checkEscape(keys);
      } catch (e) {
        if (e instanceof Quit) return { screen: trial.screen, quit: true };
        continue;
      }
      if (keys.includes(" ") || (trial.timeout_s && t - started >= (1000 * trial.timeout_s) / gait.speed)) {
        return { screen: trial.screen, quit: false };
      }
    }
  }
}
GaitScreenPlugin.info = {
  name: "gait-screen",
  version: "1.0.0",
  parameters: {
    screen: { type: ParameterType.STRING, default: "instructions" },
    timeout_s: { type: ParameterType.FLOAT, default: null },
  },
  data: { screen: { type: ParameterType.STRING }, quit: { type: ParameterType.BOOL } },
};

class GaitSearchPlugin {
  constructor(jsPsych) {
    this.jsPsych = jsPsych;
  }

  async trial(display, trial) {
    display.appendChild(gait.canvas().canvas);
    for (;;) {
      try {
        return await this.run(trial.spec);
      } catch (e) {
        if (e instanceof Quit) return { quit: true };
        if (!(e instanceof Restart)) throw e;
      }
    }
  }

  /** Show draw(elapsed s) until `seconds` (divided by speed) have passed, frame-locked. */
  async hold(seconds, draw, intervals) {
    let start = null, last = null;
    const period = 1000 / gait.refreshHz;
    for (;;) {
      const t = await gait.frame();
      if (start === null) start = t;
      const { ctx, width, height } = gait.canvas();
      gait.clear(ctx, width, height);
      draw(ctx, (t - start) / 1000, gait.layout(width, height), width, height);
      if (last !== null) intervals.push(t - last);
      last = t;
      await checkEscape(gait.takeKeys());
      // the next frame would start the next display: this one was the hold's last
      if (t + period - start >= (1000 * seconds) / gait.speed - period / 2) return;
    }
  }

  async run(spec) {
    const tr = gait.study.trial, d = gait.study.display;
    const intervals = [];
    const cross = (ctx, lay) => {
      const [x, y] = lay.middle, arm = 0.4 * lay.ppd * lay.scale;
      ctx.strokeStyle = rgb(d.figure_colour);
      ctx.lineWidth = Math.max(2, 0.08 * lay.ppd * lay.scale);
      ctx.beginPath();
      ctx.moveTo(x - arm, y);
      ctx.lineTo(x + arm, y);
      ctx.moveTo(x, y - arm);
      ctx.lineTo(x, y + arm);
      ctx.stroke();
    };
    await this.hold(tr.fixation_s, (ctx, t, lay) => cross(ctx, lay), intervals);
    const alone = gait.clipKey(spec.target, null);
    await this.hold(tr.target_s, (ctx, t, lay) => gait.drawFigure(ctx, alone, lay.middle, t, spec.target_phase, lay), intervals);
    await this.hold(tr.blank_s, () => {}, intervals);
    const keys = spec.positions.map((w) => gait.clipKey(w, w === spec.target ? spec.m : 0));
    const search = (ctx, t, lay) => {
      if (d.boxes) {
        ctx.strokeStyle = rgb(d.figure_colour.map((c, k) => 0.35 * c + 0.65 * d.background[k]));
        ctx.lineWidth = 2;
        for (const [x, y] of lay.centres) ctx.strokeRect(x - lay.cell[0] / 2, y - lay.cell[1] / 2, lay.cell[0], lay.cell[1]);
      }
      keys.forEach((k, i) => gait.drawFigure(ctx, k, lay.centres[i], t, spec.phases[i], lay));
    };
    gait.clicks = [];
    let onset = null, last = null, rt = null, timedOut = false, lay = null;
    const clicks = [];
    while (rt === null) {
      const t = await gait.frame();
      const c = gait.canvas();
      lay = gait.layout(c.width, c.height);
      gait.clear(c.ctx, c.width, c.height);
      search(c.ctx, onset === null ? 0 : (t - onset) / 1000, lay, c.width, c.height);
      if (onset === null) {
        onset = t; // the timestamp of the frame that first shows the search display
        gait.current = { spec: spec, onset: onset, layout: lay };
        if (gait.autopilot) gait.autopilot.search(spec, onset, lay);
      } else {
        intervals.push(t - last);
      }
      last = t;
      await checkEscape(gait.takeKeys());
      for (const click of gait.clicks.splice(0)) {
        if (rt !== null || click.t < onset) continue; // a click before the display is not an answer
        const pos = hit(lay, click.x, click.y);
        clicks.push([(click.t - onset) / 1000, pos]);
        if (pos === spec.target_position || (tr.response === "single_choice" && pos !== null)) rt = (click.t - onset) / 1000;
      }
      if (rt === null && tr.search_timeout_s > 0 && t - onset >= (1000 * tr.search_timeout_s) / gait.speed) {
        timedOut = true;
        break;
      }
    }
    gait.current = null;
    const answered = clicks.filter((c) => c[1] !== null);
    const correct = answered.length > 0 && answered[0][1] === spec.target_position &&
      (tr.response === "until_correct" || rt !== null);
    await this.hold(tr.iti_s, () => {}, []);
    const period = 1000 / gait.refreshHz;
    return {
      quit: false,
      row: {
        trial: spec.trial, block: spec.block, practice: spec.practice, target: spec.target, m: spec.m,
        distractors: spec.distractors, positions: spec.positions, target_position: spec.target_position,
        rt: rt === null ? null : rt * gait.speed, correct: correct, n_clicks: clicks.length,
        clicks: clicks.map(([t, p]) => [Math.round(t * gait.speed * 1e6) / 1e6, p]),
        onset_time: onset / 1000, speed: gait.speed,
        dropped_frames: intervals.filter((v) => v > 1.5 * period).length,
        max_frame_interval_ms: intervals.length ? Math.max(...intervals) : 0,
        timed_out: timedOut, click_clock: "browser-event", frame_timing: "raf", simulated: !!gait.autopilot,
      },
      frame_intervals_ms: intervals.map((v) => Math.round(v * 1000) / 1000),
    };
  }
}
GaitSearchPlugin.info = {
  name: "gait-search",
  version: "1.0.0",
  parameters: { spec: { type: ParameterType.OBJECT, default: undefined } },
  data: { row: { type: ParameterType.OBJECT }, quit: { type: ParameterType.BOOL } },
};

function hit(lay, x, y) {
  for (let k = 0; k < lay.centres.length; k++) {
    const [cx, cy] = lay.centres[k];
    if (Math.abs(cx - x) <= lay.cell[0] / 2 && Math.abs(cy - y) <= lay.cell[1] / 2) return k;
  }
  return null;
}

window.jsPsychGaitScreen = GaitScreenPlugin;
window.jsPsychGaitSearch = GaitSearchPlugin;

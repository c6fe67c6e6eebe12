/* The online session: load and verify the export, check the display, calibrate, run the trial list
 * run_session would run for this subject and session in the sequence the task defines (study.json's
 * "task", experiment/task.py), and record every finished trial at the task's commit.
 *
 * URL parameters: subject, session (default 1); speed (as run_session --speed; default 1; only with autopilot);
 * pxPerCm (skip the card calibration); autopilot=1 (the model observer's answers, exported with
 * export_online --autopilot, clicked by the page itself), autopilot=external (the page publishes
 * where and when to click in window.gait.pending, for a driver that clicks with real input events)
 * or autopilot=replay (the page publishes each screen and phase as it begins in window.gait.events,
 * for a driver replaying a fixed schedule: experiment/script.py). With study.json's online.platform, the
 * platform's IDs (Prolific PROLIFIC_PID, STUDY_ID, SESSION_ID; SONA id; MTurk workerId, assignmentId,
 * hitId); under JATOS without subject, the label comes from the batch session (claimLabel). Under
 * JATOS every parameter may also come from the study link (jatos.urlQueryParameters).
 *
 * Records: one JSON line per event ("start", "trial", "resume" after a reload or a return under JATOS,
 * "display" when the display changed in a trial, "fullscreen" when full screen began, ended or was
 * refused, "end"), each {body, prev, hash} with
 * hash = SHA-256(prev + body) chaining the lines, so that an edited or reordered line is found by
 * import_online (a check against accidents and naive edits, not a signature). Each line is kept in
 * localStorage at once and, with JATOS (jatos.js loaded), appended to the study result; on a static
 * host the file is offered as a download at the end; a reload there continues the session after its
 * last finished trial.
 */
/* global jsPsychModule, jatos */
"use strict";

(function () {
  const gait = window.gait;
  const params = new URLSearchParams(window.location.search);
  const LABEL = /^[A-Za-z0-9]{1,64}$/;
  const CARD_CM = 8.56; // ISO/IEC 7810 ID-1 card width

  /** Refuse to go on: `shown` is what the participant reads (their study's words; by default that
   * the study cannot run and to tell the experimenter), `message` the details, for the console and
   * gait.error; `how`: the participant is sent back with that code (a screened-out display). */
  function fail(message, shown, how) {
    const loadingEl = document.getElementById("gait-loading");
    shown = shown || (gait.study ? gait.study.task.strings.broken : loadingEl && loadingEl.dataset.broken) || message;
    document.body.innerHTML = "";
    const p = document.createElement("pre");
    p.id = "gait-error";
    p.style.cssText = "color:#fff;background:#333;padding:2em;font:16px sans-serif;white-space:pre-wrap";
    p.textContent = shown || message;
    document.body.appendChild(p);
    console.error(message); // what went wrong, for the experimenter; the participant reads `shown`
    if (how) sendBack(how, document.body, true);
    gait.state = "refused";
    gait.error = message;
    throw new Error(message);
  }

  /* ---------------------------------------------------------------- the recruiting platform */
  const PLATFORM_ID = /^[A-Za-z0-9_-]{1,128}$/;

  /** A parameter of the page's link (JATOS hands a study link's on in jatos.urlQueryParameters). */
  function linkParam(name) {
    const v = params.get(name);
    if (v !== null) return v;
    const q = window.jatos && jatos.urlQueryParameters;
    return q && q[name] !== undefined && q[name] !== null ? String(q[name]) : null;
  }

  /** The platform's IDs of this participant ({platform, ids}), null without a platform; a link
   * without the participant's own ID (or with one that is not an ID) is refused in their language. */
  function recruitment(online, strings) {
    if (online.platform === "none") return null;
    const ids = {};
    for (const name of online.ids) {
      const v = linkParam(name);
      if (v === null || v === "") continue;
      if (!PLATFORM_ID.test(v)) fail(`${name}=${v}: a platform ID is letters, digits, _ and - only`, strings.link_incomplete);
      ids[name] = v;
    }
    const own = online.ids[0];
    if (!ids[own]) fail(`the link has no ${own}: open the study from ${online.platform}'s link`, strings.link_incomplete);
    if (online.platform === "mturk" && ids.assignmentId === "ASSIGNMENT_ID_NOT_AVAILABLE") {
      fail("an MTurk preview (assignmentId=ASSIGNMENT_ID_NOT_AVAILABLE)", strings.preview);
    }
    return { platform: online.platform, ids: ids, id: ids[own] };
  }

  /** Under JATOS, the planned label this participant holds, or the first no one holds, from the batch
   * session's claims (label -> platform ID); null when every label is held. JATOS versions the batch
   * session: of two participants claiming at once one write is refused, and that one looks again. */
  async function claimLabel(planned, who) {
    const batch = jatos.batchSession;
    for (let attempt = 0; attempt < 200; attempt++) {
      const claims = batch.get("claims");
      const mine = claims ? Object.keys(claims).find((l) => claims[l] === who) : undefined;
      if (mine !== undefined) return mine;
      const free = planned.find((l) => !claims || !(l in claims));
      if (free === undefined) return null;
      try {
        await (claims ? batch.add(`/claims/${free}`, who) : batch.add("/claims", { [free]: who }));
      } catch (e) {
        /* another participant's claim came first: look again */
      }
      await pause(10 + 90 * Math.random());
    }
    throw new Error("the batch session took no claim in 200 tries");
  }

  /** Where the participant goes at the end, and with which code: `how` the session ended
   * ("completed", "aborted", "screened_out"). A completed session goes back wherever the protocol
   * names a completion URL; the others only with their own code. Shown on `box`; with `leave` (the
   * records are safe: sent, or there are none) the page leaves after a few seconds, otherwise the
   * participant follows a link once they have downloaded the file (a model observer's session never
   * leaves: it is nobody's submission). */
  function sendBack(how, box, leave) {
    const o = gait.study.online, strings = gait.study.task.strings;
    if (!o || o.platform === "none" || !gait.recruitment) return;
    const code = o.codes[how];
    if (how !== "completed" && !code) return;
    const url = o.redirect ? o.redirect.replace("{code}", encodeURIComponent(code)).replace("{id}", encodeURIComponent(gait.recruitment.id)) : "";
    gait.sentBack = { how: how, code: code, url: url };
    const text = document.createElement("p");
    text.id = "gait-code";
    // a stopped or screened-out session's code is labelled as what it is, never as a completion code
    const label = strings[`code_${how}`] || strings.code;
    text.textContent = [code ? label.replace("{code}", code) : "", url && leave ? strings.sending_back : ""]
      .filter((t) => t).join("\n");
    box.appendChild(text);
    if (url && !leave) {
      const a = document.createElement("a");
      a.id = "gait-return";
      a.href = url;
      a.textContent = strings.return_link;
      a.style.cssText = "color:#fff;font:24px sans-serif";
      box.appendChild(a);
    }
    if (!url || !leave || gait.simulated) return;
    setTimeout(() => {
      if (gait.jatos) jatos.endStudyAndRedirect(url, how === "completed", how);
      else window.location.assign(url);
    }, 4000);
  }

  async function sha256(data) {
    const bytes = typeof data === "string" ? new TextEncoder().encode(data) : data;
    const digest = await crypto.subtle.digest("SHA-256", bytes);
    return Array.from(new Uint8Array(digest)).map((b) => b.toString(16).padStart(2, "0")).join("");
  }

  async function fetchChecked(name, expected, as, progress) {
    const resp = await fetch(name);
    if (!resp.ok) fail(`${name} could not be loaded (${resp.status}); the export is incomplete`);
    const bytes = await readAll(resp, progress || (() => {}));
    if (expected && (await sha256(bytes)) !== expected) fail(`${name} does not match its SHA-256: the export was changed`);
    return as === "json" ? JSON.parse(new TextDecoder().decode(bytes)) : bytes;
  }

  /* ---------------------------------------------------------------- records */
  const lines = [];
  let prev = "";
  let chain = Promise.resolve();
  const pause = (ms) => new Promise((r) => setTimeout(r, ms));

  /** Under JATOS, where this session has got to, kept in the batch session (progress: label-session
   * -> {who, prev, done, status}) after each record JATOS took: a participant who comes back in another
   * study result (the platform's link again, in another browser) continues their own session in the
   * same chain, and import_online joins the two results' records. who: the platform ID (null for a
   * label from the link). */
  const carry = { key: null, who: null, done: [], status: null, history: [] };
  async function saveProgress() {
    const batch = jatos.batchSession;
    const entry = { who: carry.who, prev: prev, done: carry.done.slice(), status: carry.status,
      history: carry.history.slice() };
    for (let attempt = 0; attempt < 50; attempt++) {
      try {
        await (batch.get("progress") ? batch.add(`/progress/${carry.key}`, entry)
          : batch.add("/progress", { [carry.key]: entry }));
        return;
      } catch (e) {
        await pause(10 + 90 * Math.random()); // another participant's write came first: again
      }
    }
    gait.progressUnsaved = true; // a participant who comes back starts this session again
  }

  function record(payload) {
    // into the history at once: the next trial may choose its level before the line is written
    if (payload.type === "trial") remember(payload.row);
    chain = chain.then(async () => {
      const body = JSON.stringify(payload);
      const hash = await sha256(prev + body);
      const line = JSON.stringify({ body: body, prev: prev, hash: hash });
      prev = hash;
      lines.push(line);
      try {
        localStorage.setItem(gait.storageKey, lines.join("\n") + "\n");
      } catch (e) { /* storage full or disabled: JATOS or the final download still has it */ }
      if (gait.jatos) {
        try {
          await jatos.appendResultData(line + "\n");
          if (carry.key) {
            if (payload.type === "trial") {
              carry.done.push(payload.row.trial);
              if (!payload.row.practice) carry.history.push(recorded(payload.row)); // in step with done
            }
            if (payload.type === "end") carry.status = payload.status;
            await saveProgress();
          }
        } catch (e) {
          gait.unsent = true; // the server did not take it: the end screen offers the whole file instead
        }
      }
    });
    return chain;
  }
  gait.records = () => chain.then(() => lines.join("\n") + "\n");

  /* The adaptive design's history: (m, rt s or null) of each main trial recorded, as the table will
   * hold them (6 decimals, core/trial_schema.py's as_recorded), so the page chooses from what
   * run_session would read back after a resume (experiment/design.py's LevelChooser). */
  gait.history = [];
  const asRecorded = (v) => Number(v.toFixed(6));
  const recorded = (row) => [asRecorded(row.m), row.rt === null ? null : asRecorded(row.rt)];
  function remember(row) {
    if (!row.practice) gait.history.push(recorded(row));
  }

  /** A trial the page chooses the level of (m null): chosen as it begins, from the history and the
   * session seed (web/adaptive.js, the lab's algorithm), its target's clip and achieved level with it. */
  function chooseLevel(spec, adaptive) {
    const c = gait.adaptive.choose(gait.history, spec.adaptive_seed, adaptive.settings);
    const k = adaptive.settings.levels.indexOf(c.m);
    spec.m = c.m;
    spec.level_index = k;
    spec.achieved_m = adaptive.achieved[spec.target][k];
    spec.clips.search[spec.target_position] = adaptive.target_clips[spec.target][k];
    spec.choice = c;
  }

  /** The last thing a participant sees: whether the session ended or was stopped, what happens next,
   * and the file where the results were not sent. */
  function finish(sent, stopped) {
    document.body.innerHTML = "";
    const box = document.createElement("div");
    box.id = "gait-end";
    box.style.cssText = "position:fixed;inset:0;display:flex;flex-direction:column;align-items:center;" +
      "justify-content:center;gap:2em;color:#fff;font:20px sans-serif;text-align:center;white-space:pre-line";
    const text = document.createElement("p");
    text.textContent = gait.study.task.strings[(stopped ? "stopped_" : "") + (sent ? "sent" : "download")];
    box.appendChild(text);
    document.body.appendChild(box);
    if (sent) return Promise.resolve();
    return gait.records().then((records) => {
      const a = document.createElement("a");
      a.href = URL.createObjectURL(new Blob([records], { type: "application/x-ndjson" }));
      a.download = `gait-sub-${gait.subject}_ses-${gait.session}.jsonl`;
      a.id = "gait-download";
      a.textContent = gait.study.task.strings.download_link;
      a.style.cssText = "color:#fff;font:24px sans-serif";
      box.appendChild(a);
    });
  }

  /** The loading screen's text (index.html shows it from the start), with the share loaded. */
  function loading(fraction) {
    const el = document.getElementById("gait-loading");
    if (el && gait.study) el.textContent = gait.study.task.strings.loading.replace("{percent}", Math.floor(100 * fraction));
  }

  /** Bytes of a response, reporting progress(received bytes) as they arrive. */
  async function readAll(resp, progress) {
    if (!resp.body || !resp.body.getReader) return new Uint8Array(await resp.arrayBuffer());
    const reader = resp.body.getReader(), parts = [];
    let got = 0;
    for (;;) {
      const { done, value } = await reader.read();
      if (done) break;
      parts.push(value);
      got += value.length;
      progress(got);
    }
    const out = new Uint8Array(got);
    let at = 0;
    for (const part of parts) {
      out.set(part, at);
      at += part.length;
    }
    return out;
  }

  /* ---------------------------------------------------------------- the scripted participant */
  function makeAutopilot(mode, plans, spaceAfterS) {
    const queue = [];
    const pilot = {
      mode: mode,
      /** As experiment/autopilot.py: SPACE on every text screen, the observer's clicks on each search. */
      phase(name, spec, t, lay) {
        // a search's clicks belong to it: once anything else begins (its feedback, a pause for the
        // display, a screen) those not yet made are void, and none may hold back a key due behind it
        for (let k = queue.length - 1; k >= 0; k--) if (queue[k].key === undefined) queue.splice(k, 1);
        gait.pending = null;
        if (name.startsWith("screen:")) {
          queue.push({ at: t + (1000 * spaceAfterS) / gait.speed, key: " " });
          return;
        }
        if (name !== "search") return;
        const planned = plans[String(spec.trial)];
        const plan = planned && planned.by_level ? planned.by_level[spec.level_index] : planned;
        if (!plan) return;
        plan.order.forEach((pos, k) => {
          const [x, y] = lay.centres[pos];
          queue.push({ at: t + (1000 * plan.times[k]) / gait.speed, x: x, y: y, pos: pos, trial: spec.trial });
        });
      },
      tick() {
        const now = performance.now();
        queue.sort((a, b) => a.at - b.at);
        while (queue.length && (queue[0].key !== undefined ? queue[0].at <= now : true)) {
          const next = queue[0];
          if (next.key !== undefined) {
            queue.shift();
            gait.keys.push({ key: next.key, t: now });
            continue;
          }
          if (mode === "external") {
            // a driver clicks at (x, y) once due and then calls gait.clicked()
            gait.pending = { x: next.x, y: next.y, due: next.at, pos: next.pos, trial: next.trial };
            break;
          }
          if (next.at > now) break;
          queue.shift();
          document.getElementById("gait-canvas").dispatchEvent(
            new PointerEvent("pointerdown", { clientX: next.x, clientY: next.y, button: 0, bubbles: true }));
        }
        requestAnimationFrame(pilot.tick);
      },
    };
    gait.clicked = () => {
      queue.sort((a, b) => a.at - b.at);
      if (queue.length && queue[0].key === undefined) queue.shift();
      gait.pending = null;
    };
    requestAnimationFrame(pilot.tick);
    return pilot;
  }

  /* ---------------------------------------------------------------- steps before the trials */
  async function measureRefresh() {
    const stamps = [];
    for (let k = 0; k < 61; k++) stamps.push(await gait.frame());
    const intervals = stamps.slice(1).map((t, k) => t - stamps[k]).sort((a, b) => a - b);
    return 1000 / intervals[Math.floor(intervals.length / 2)];
  }

  async function calibrate() {
    if (params.get("pxPerCm")) {
      const v = Number(params.get("pxPerCm"));
      if (!(v > 5 && v < 500)) fail(`pxPerCm=${params.get("pxPerCm")}: expected CSS pixels per cm, 5-500`);
      return { pxPerCm: v, method: "url" };
    }
    // the credit-card method: the participant matches a card's width with the arrow keys
    let width = 320;
    const box = document.createElement("div");
    // border-box: the border is inside the width the participant matches to the card
    box.style.cssText = "position:fixed;left:50%;top:40%;transform:translate(-50%,-50%);box-sizing:border-box;" +
      "border:2px solid #fff;border-radius:12px;background:#666";
    const text = document.createElement("p");
    text.style.cssText = "position:fixed;left:0;right:0;top:65%;text-align:center;color:#fff;font:20px sans-serif;white-space:pre-line";
    text.textContent = gait.study.task.strings.calibrate;
    document.body.append(box, text);
    for (;;) {
      box.style.width = `${width}px`;
      box.style.height = `${(width * 5.398) / 8.56}px`;
      await gait.frame();
      const keys = gait.takeKeys();
      if (keys.includes("arrowright")) width += 2;
      if (keys.includes("arrowleft")) width = Math.max(100, width - 2);
      if (keys.includes("arrowup")) width += 20;
      if (keys.includes("arrowdown")) width = Math.max(100, width - 20);
      if (keys.includes(" ")) break;
    }
    box.remove();
    text.remove();
    await gait.fullscreenSettled(); // the SPACE asked for full screen: the size check is of what it gives
    return { pxPerCm: width / CARD_CM, method: "credit card" };
  }

  /* ---------------------------------------------------------------- the session */
  async function main() {
    gait.state = "loading";
    const sealed = document.querySelector('meta[name="gait-study-sha256"]');
    const index = await fetchChecked("study.json", sealed && sealed.content, "json");
    gait.study = index;
    const strings = index.task.strings, online = index.online || { platform: "none" };
    gait.jatos = typeof jatos !== "undefined";
    const session = linkParam("session") || "1";
    if (!LABEL.test(session)) fail(`session=${session}: letters and digits only`, strings.link_incomplete);
    gait.recruitment = recruitment(online, strings);
    gait.fullscreen.wanted = true;
    let subject = linkParam("subject"), labelFrom = "link";
    if (!subject && gait.recruitment) {
      if (!gait.jatos) {
        fail(`a ${online.platform} link without ?subject= on a static host: one link for everyone cannot give each ` +
          "participant their own planned label; run the study under JATOS, or give each participant a link with " +
          "?subject=<label> (README 'The study online')", strings.link_incomplete);
      }
      const planned = Object.keys(index.files.sessions).filter((k) => k.endsWith(`/${session}`))
        .map((k) => k.slice(0, k.lastIndexOf("/")));
      subject = await claimLabel(planned, gait.recruitment.id);
      if (subject === null) {
        fail(`every planned subject label of session ${session} is held by another participant (export_online ` +
          "--subjects plans more)", strings.study_full);
      }
      labelFrom = "batch session";
    }
    if (!subject || !LABEL.test(subject)) {
      fail(`The link needs ?subject=<label> (letters and digits), got ${subject}`, strings.link_incomplete);
    }
    gait.subject = subject;
    gait.session = session;
    gait.speed = Number(params.get("speed") || 1);
    if (!(gait.speed > 0 && gait.speed < 1000)) fail(`speed=${params.get("speed")}: a positive number`);
    const key = `${subject}/${session}`, own = index.files.sessions[key];
    if (!own) fail(`This export has no trial list for subject ${subject}, session ${session}; ` +
      `export_online --subjects makes one per planned participant`, strings.link_incomplete);
    const mode = params.get("autopilot");
    // a participant's link cannot script the clicks, shorten the holds or scale the recorded times:
    // those are for an export made for tests and demos, whose every session is simulated
    if ((mode || params.get("speed") !== null) && !index.testing) {
      fail("autopilot= and speed= work only in an export made for testing (export_online --testing or --autopilot)",
        strings.link_incomplete);
    }
    if (gait.speed !== 1 && !mode) fail(`speed=${params.get("speed")}: only with autopilot (a model observer's demo)`);
    if (index.testing) gait.simulated = true;
    if (mode && mode !== "replay" && !index.files.autopilot) {
      fail("autopilot: this export has no model observer answers (export_online --autopilot)");
    }
    // this participant's own trial list and the clips: the loading screen counts their bytes
    const wanted = [own, index.files.clips].concat(mode && mode !== "replay" ? [index.files.autopilot] : []);
    const total = wanted.reduce((n, f) => n + f.bytes, 0), got = wanted.map(() => 0);
    const progress = (k) => (n) => {
      got[k] = n;
      loading(got.reduce((a, b) => a + b, 0) / total);
    };
    loading(0);
    const trials = await fetchChecked(own.name, own.sha256, "json", progress(0));
    const bin = await fetchChecked(index.files.clips.name, index.files.clips.sha256, null, progress(1));
    gait.clips = {};
    for (const [name, c] of Object.entries(index.clips)) {
      gait.clips[name] = { frames: c.frames, points: c.points, data: new Float32Array(bin.buffer, c.offset, c.frames * c.points * 2) };
    }
    gait.storageKey = `gait-${index.export_id}-sub-${subject}_ses-${session}`;
    let plans = null;
    if (mode === "replay") {
      gait.events = [];
      gait.simulated = true;
    } else if (mode) {
      const all = await fetchChecked(index.files.autopilot.name, index.files.autopilot.sha256, "json", progress(2));
      plans = all.sessions[key];
      if (!plans) fail(`autopilot: no answers for subject ${subject}, session ${session}`);
      gait.simulated = true;
      gait.autopilot = makeAutopilot(mode === "external" ? "external" : "self", plans.trials, all.space_after_s);
    }

    // a reload on a static host: the records so far are in localStorage, and the session goes on
    // after them (as run_session --resume), in the same chain; the trial in progress is run again
    const saved = gait.jatos ? null : localStorage.getItem(gait.storageKey);
    let done = new Set(), carried = false;
    if (gait.jatos) {
      // under JATOS: where this session got to in an earlier study result (saveProgress)
      carry.key = `${subject}-${session}`;
      carry.who = gait.recruitment ? gait.recruitment.id : null;
      const all = jatos.batchSession.get("progress"), had = all && all[carry.key];
      if (had) {
        if (had.who !== carry.who) {
          fail(`subject ${subject} session ${session} was begun by another participant (platform ID ${had.who})`,
            strings.link_incomplete);
        }
        if (had.status) {
          carry.key = null; // nothing more is recorded: the session ended
          await finish(true, had.status === "aborted");
          sendBack(had.status, document.getElementById("gait-end"), true);
          gait.state = "finished";
          return;
        }
        prev = had.prev;
        carry.done = had.done.slice();
        carry.history = (had.history || []).slice();
        gait.history = carry.history.slice();
        done = new Set(had.done);
        carried = true;
      }
    }
    if (saved) {
      const old = saved.split("\n").filter((l) => l);
      const bodies = old.map((l) => JSON.parse(JSON.parse(l).body));
      lines.push(...old);
      prev = JSON.parse(old[old.length - 1]).hash;
      const ended = bodies.find((b) => b.type === "end");
      if (ended) {
        await finish(false, ended.status === "aborted");
        sendBack(ended.status, document.getElementById("gait-end"), false);
        gait.state = "finished";
        return;
      }
      done = new Set(bodies.filter((b) => b.type === "trial").map((b) => b.row.trial));
      bodies.filter((b) => b.type === "trial").forEach((b) => remember(b.row));
    }
    const remaining = trials.filter((t) => !done.has(t.trial));
    const loadingText = document.getElementById("gait-loading");
    if (loadingText) loadingText.remove();

    gait.state = "checking";
    gait.loadedMs = performance.now(); // everything loaded and verified (ms since navigation)
    gait.refreshHz = await measureRefresh();
    if (gait.refreshHz < 0.95 * index.display_rate) {
      fail(`${strings.slow_display}\n(${gait.refreshHz.toFixed(1)} Hz measured, ${index.display_rate} Hz needed)`,
        strings.slow_display, "screened_out");
    }
    const cal = await calibrate();
    gait.pxPerCm = cal.pxPerCm;
    gait.dpr = window.devicePixelRatio || 1; // the zoom the calibration holds at
    const lay = gait.layout(window.innerWidth, window.innerHeight);
    if (lay.scale < 1) {
      fail(`${strings.too_small}\n(${window.innerWidth}x${window.innerHeight} CSS px at ${lay.ppd.toFixed(1)} px/degree; ` +
        `figures would be drawn at ${(100 * lay.scale).toFixed(1)} %)`, strings.too_small, "screened_out");
    }
    await record({
      type: saved || carried ? "resume" : "start", export_id: index.export_id, subject: subject, session: session, speed: gait.speed,
      simulated: !!gait.simulated, observer: plans ? plans.observer : null, observer_seed: plans ? plans.seed : null,
      user_agent: navigator.userAgent, refresh_hz: gait.refreshHz, px_per_cm: gait.pxPerCm, calibration: cal.method,
      window_px: [window.innerWidth, window.innerHeight], device_pixel_ratio: window.devicePixelRatio || 1,
      screen_px: [screen.width, screen.height], ppd: lay.ppd, jatos: gait.jatos, started: new Date().toISOString(),
      fullscreen: !!document.fullscreenElement, fullscreen_refused: gait.fullscreen.refused,
      recruitment: gait.recruitment ? { platform: gait.recruitment.platform, ids: gait.recruitment.ids } : null,
      label_from: labelFrom,
      jatos_ids: gait.jatos ? { worker_id: jatos.workerId ?? null, study_result_id: jatos.studyResultId ?? null,
        batch_id: jatos.batchId ?? null } : null,
    });

    // full screen begun, ended or refused, as it happens (from here on; the start record says how it began)
    gait.onFullscreen = (on, refused) => record({
      type: "fullscreen", on: on, refused: refused, window_px: [window.innerWidth, window.innerHeight],
      at: new Date().toISOString(),
    });
    // each change of the display during a trial, as it happens (the trial is shown again)
    gait.noteDisplay = (spec, kinds) => record({
      type: "display", trial: spec ? spec.trial : null, kinds: kinds, window_px: [window.innerWidth, window.innerHeight],
      device_pixel_ratio: window.devicePixelRatio || 1, visibility: document.visibilityState, at: new Date().toISOString(),
    });

    // the task's sequence over the trials still to do (experiment/task.py; run_session's Session.run)
    const seq = index.task.sequence;
    const textScreen = (name, timeout) => ({ type: window.jsPsychGaitScreen, screen: name, timeout_s: timeout ?? null });
    const timeline = remaining.length ? [textScreen(saved || carried ? seq.resumed : seq.first)] : [];
    // how many page loads have begun each trial: one a reload ended inside is shown again, and its
    // row's interruptions count that showing (kept beside the records in this browser's storage)
    const begunKey = `${gait.storageKey}-begun`;
    let begun = {};
    try {
      begun = JSON.parse(localStorage.getItem(begunKey) || "{}");
    } catch (e) { /* unreadable: counted from here */ }
    remaining.forEach((spec, k) => {
      timeline.push({
        type: window.jsPsychGaitSearch, spec: spec, shown_before: begun[spec.trial] || 0,
        begin: () => {
          if (spec.m === null && !spec.practice) chooseLevel(spec, index.adaptive);
          begun[spec.trial] = (begun[spec.trial] || 0) + 1;
          try {
            localStorage.setItem(begunKey, JSON.stringify(begun));
          } catch (e) { /* storage full or disabled: the count starts again */ }
        },
        commit: (rec) => record({ type: "trial", row: rec.row, frame_intervals_ms: rec.frame_intervals_ms }),
      });
      const between = k + 1 < remaining.length ? gait.between(spec, remaining[k + 1]) : null;
      if (between) timeline.push(textScreen(between));
    });
    timeline.push(textScreen(seq.last, seq.last_timeout_s));
    const jsPsych = jsPsychModule.initJsPsych({ display_element: "gait-display" });
    // Escape then Y on any screen ends the session: every later node is skipped
    const wrapped = timeline.map((node) => ({
      timeline: [node], conditional_function: () => !gait.quit,
      on_timeline_finish: () => {
        const last = jsPsych.data.getLastTrialData().values()[0];
        if (last && last.quit) gait.quit = true;
      },
    }));
    gait.state = "running";
    await jsPsych.run(wrapped);
    await gait.records();
    const finished = lines.filter((l) => JSON.parse(JSON.parse(l).body).type === "trial").length;
    const status = gait.quit ? "aborted" : "completed";
    gait.onFullscreen = null; // nothing follows a session's end record
    await record({ type: "end", status: status, trials_finished: finished, ended: new Date().toISOString() });
    const sent = gait.jatos && !gait.unsent;
    await finish(sent, gait.quit);
    sendBack(status, document.getElementById("gait-end"), sent);
    if (sent && !(gait.sentBack && gait.sentBack.url && !gait.simulated)) { // else jatos.endStudyAndRedirect ends it
      await new Promise((r) => setTimeout(r, (1000 * seq.last_timeout_s) / gait.speed));
      jatos.endStudy(true, status);
    }
    gait.state = "finished";
  }

  const start = () => gait.state === "refused" ? null : main().catch((e) => {
    if (gait.state !== "refused") fail(`The experiment stopped: ${e.message}`);
  });
  if (typeof jatos !== "undefined") jatos.onLoad(start);
  else window.addEventListener("load", start);
})();

/* The adaptive design's level chooser, the page's copy of experiment/adaptive.py (read its docstring
 * for the model and the rule): the same history and seed give the same next level here and in
 * run_session, checked against the shared vectors tests/experiment/adaptive_vectors.json by
 * tests/experiment/adaptive.test.js (node --test) and tests/experiment/test_adaptive.py alike.
 * Every step is the Python one; the criterion is rounded to six digits of its range over the candidates
 * before ranking, so a last-bit difference of Math.exp, Math.log or Math.cos, or of a sum's order,
 * does not change a choice.
 * Loaded in the page as window.gait.adaptive, in node as a module.
 */
"use strict";

(function (root) {
  const PRIOR_MEAN = [Math.log(2.0), 0, 0, 0, 0, 0];
  const PRIOR_PRECISION = [0.01, 0.5, 0.5, 0.5, 0.5, 1.0];
  const PRIOR_A = 2.0;
  const PRIOR_B = 0.18;
  const HYPOTHESES = 4;
  const Z = [-1.2711, -0.3246, 0.3246, 1.2711];
  const GRID_STEPS = 160;
  const GOLDEN = 0x9e3779b9;
  const MULBERRY = 0x6d2b79f5;

  function uniforms(state, count) {
    const out = new Float64Array(count);
    for (let i = 1; i <= count; i++) {
      const a = (state + Math.imul(i, MULBERRY)) >>> 0;
      let t = Math.imul(a ^ (a >>> 15), a | 1);
      t = (t + Math.imul(t ^ (t >>> 7), t | 61)) ^ t;
      out[i - 1] = ((t ^ (t >>> 14)) >>> 0) / 4294967296;
    }
    return out;
  }

  function trialState(seed, k) {
    return (seed + Math.imul(k + 1, GOLDEN)) >>> 0;
  }

  function features(m, k) {
    const u = m / 4.0;
    const u2 = u * u;
    const u3 = u2 * u;
    return [1.0, u, u2, u3, u3 * u, k / 100.0];
  }

  function shuffled(values, u, from) {
    const out = values.slice();
    let n = 0;
    for (let i = out.length - 1; i > 0; i--, n++) {
      const j = Math.floor(u[from + n] * (i + 1));
      const keep = out[i];
      out[i] = out[j];
      out[j] = keep;
    }
    return out;
  }

  function cholesky(p) {
    const n = p.length;
    const low = p.map(() => new Array(n).fill(0.0));
    for (let j = 0; j < n; j++) {
      let s = p[j][j];
      for (let k = 0; k < j; k++) s -= low[j][k] * low[j][k];
      low[j][j] = Math.sqrt(s);
      for (let i = j + 1; i < n; i++) {
        let t = p[i][j];
        for (let k = 0; k < j; k++) t -= low[i][k] * low[j][k];
        low[i][j] = t / low[j][j];
      }
    }
    return low;
  }

  function forward(low, v) {
    const out = [];
    for (let i = 0; i < v.length; i++) {
      let s = v[i];
      for (let k = 0; k < i; k++) s -= low[i][k] * out[k];
      out.push(s / low[i][i]);
    }
    return out;
  }

  function back(low, v) {
    const n = v.length;
    const out = new Array(n).fill(0.0);
    for (let i = n - 1; i >= 0; i--) {
      let s = v[i];
      for (let k = i + 1; k < n; k++) s -= low[k][i] * out[k];
      out[i] = s / low[i][i];
    }
    return out;
  }

  function posterior(history) {
    const p = [0, 1, 2, 3, 4, 5].map((i) => [0, 1, 2, 3, 4, 5].map((j) => (i === j ? PRIOR_PRECISION[i] : 0.0)));
    const r = PRIOR_PRECISION.map((l, i) => l * PRIOR_MEAN[i]);
    let priorQ = 0.0;
    for (let i = 0; i < 6; i++) priorQ += PRIOR_PRECISION[i] * PRIOR_MEAN[i] * PRIOR_MEAN[i];
    let yy = 0.0;
    let n = 0;
    history.forEach(([m, rt], k) => {
      if (rt === null || rt === undefined || !(Number.isFinite(rt) && rt > 0)) return;
      const x = features(m, k);
      const y = Math.log(rt);
      for (let i = 0; i < 6; i++) {
        for (let j = 0; j < 6; j++) p[i][j] += x[i] * x[j];
        r[i] += x[i] * y;
      }
      yy += y * y;
      n += 1;
    });
    const chol = cholesky(p);
    const mean = back(chol, forward(chol, r));
    let mr = 0.0;
    for (let i = 0; i < 6; i++) mr += mean[i] * r[i];
    const b = PRIOR_B + 0.5 * (yy + priorQ - mr);
    return { mean, chol, a: PRIOR_A + 0.5 * n, b: Math.max(b, 1e-9), n };
  }

  function lowestPoint(c1, c2, c3, c4) {
    let at = -1.0;
    let best = Infinity;
    for (let g = 0; g <= GRID_STEPS; g++) {
      const u = -1.0 + (2.0 / GRID_STEPS) * g;
      const f = (((c4 * u + c3) * u + c2) * u + c1) * u;
      if (f < best) {
        best = f;
        at = u;
      }
    }
    const lo = Math.max(at - 2.0 / GRID_STEPS, -1.0);
    const hi = Math.min(at + 2.0 / GRID_STEPS, 1.0);
    for (let i = 0; i < 3; i++) {
      const d1 = ((4.0 * c4 * at + 3.0 * c3) * at + 2.0 * c2) * at + c1;
      const d2 = (12.0 * c4 * at + 6.0 * c3) * at + 2.0 * c2;
      const step = d2 > 0 ? d1 / d2 : 0.0;
      at = Math.min(Math.max(at - step, lo), hi);
    }
    return at;
  }

  function draw(post, u, draws) {
    const lowest = new Float64Array(draws);
    const variance = new Float64Array(draws);
    const betas = [];
    const dof = 2.0 * post.a;
    const c = 2.0 / (9.0 * dof);
    const low = post.chol;
    for (let s = 0; s < draws; s++) {
      const z = [];
      for (let pair = 0; pair < 4; pair++) {
        const radius = Math.sqrt(-2.0 * Math.log(Math.max(u[8 * s + 2 * pair], 2 ** -32)));
        const angle = 2.0 * Math.PI * u[8 * s + 2 * pair + 1];
        z.push(radius * Math.cos(angle), radius * Math.sin(angle));
      }
      const cube = Math.max(1.0 - c + z[6] * Math.sqrt(c), 1e-3);
      const chi = dof * (cube * cube * cube);
      variance[s] = (2.0 * post.b) / chi;
      const scale = Math.sqrt(variance[s]);
      const v = new Array(6).fill(0.0);
      for (let i = 5; i >= 0; i--) {
        let t = z[i];
        for (let k = i + 1; k < 6; k++) t -= low[k][i] * v[k];
        v[i] = t / low[i][i];
      }
      const beta = post.mean.map((mu, i) => mu + scale * v[i]);
      betas.push(beta);
      lowest[s] = lowestPoint(beta[1], beta[2], beta[3], beta[4]);
    }
    return { beta: betas, variance, lowest };
  }

  function shrink(d, candidates, k) {
    const n = d.lowest.length;
    const mLow = Array.from(d.lowest, (x) => 4.0 * x);
    const sd = Array.from(d.variance, Math.sqrt);
    const invSd = sd.map((x) => 1.0 / x);
    const logSd = sd.map(Math.log);
    const step = Math.max(1, Math.floor(n / HYPOTHESES));
    const truth = [];
    for (let i = 0; i < n && truth.length < HYPOTHESES; i += step) truth.push(i);
    let s1 = 0.0;
    let s2 = 0.0;
    for (const v of mLow) {
      s1 += v;
      s2 += v * v;
    }
    const before = s2 / n - (s1 / n) * (s1 / n);
    const mu = new Float64Array(n);
    const logw = new Float64Array(n);
    return candidates.map((m) => {
      const x = features(m, k);
      for (let s = 0; s < n; s++) {
        let e = x[0] * d.beta[s][0];
        for (let j = 1; j < 6; j++) e = e + x[j] * d.beta[s][j];
        mu[s] = e;
      }
      let spread = 0.0;
      for (const t of truth) {
        for (const z of Z) {
          const y = mu[t] + sd[t] * z;
          let top = -Infinity;
          for (let s = 0; s < n; s++) {
            const r = (y - mu[s]) * invSd[s];
            logw[s] = -0.5 * r * r - logSd[s];
            if (logw[s] > top) top = logw[s];
          }
          let total = 0.0;
          let m1 = 0.0;
          let m2 = 0.0;
          for (let s = 0; s < n; s++) {
            const w = Math.exp(logw[s] - top);
            total += w;
            m1 += w * mLow[s];
            m2 += w * (mLow[s] * mLow[s]);
          }
          const mean = m1 / total;
          spread += m2 / total - mean * mean;
        }
      }
      return before - spread / (truth.length * Z.length);
    });
  }

  function fixedRule(k, seed, s) {
    const n = s.fixed_levels.length;
    const orders = uniforms(trialState(seed, -1), 2 * (n - 1));
    if (k < s.burn_in) return ["burn_in", shuffled(s.fixed_levels, orders, 0)[k % n]];
    const j = k - s.burn_in;
    const slots = Math.floor((j + 1) * s.fixed_share + 1e-9);
    if (slots > Math.floor(j * s.fixed_share + 1e-9)) {
      return ["fixed", shuffled(s.fixed_levels, orders, n - 1)[(slots - 1) % n]];
    }
    return [null, 0.0];
  }

  /* The next main trial's level and the posterior that chose it: history [[m, rt or null], ...] in
   * order, seed the session's 32-bit seed, settings as AdaptiveSettings.as_dict() gives them. */
  function choose(history, seed, settings) {
    const s = settings;
    const k = history.length;
    const post = posterior(history);
    const u = uniforms(trialState(seed, k), 8 * s.draws + 1);
    const d = draw(post, u, s.draws);
    const mLow = Array.from(d.lowest, (x) => 4.0 * x).sort((a, b) => a - b);
    const mid = Math.floor(mLow.length / 2);
    const median = mLow.length % 2 ? mLow[mid] : 0.5 * (mLow[mid - 1] + mLow[mid]);
    let edges = 0;
    for (const x of d.lowest) edges += Math.abs(x) >= 1.0 - 1e-12 ? 1 : 0;
    const summary = {
      lowest_median: median,
      lowest_lo: mLow[Math.floor(0.025 * mLow.length)],
      lowest_hi: mLow[Math.ceil(0.975 * mLow.length) - 1],
      lowest_at_edge: edges / mLow.length,
    };
    const [rule, level] = fixedRule(k, seed, s);
    if (rule !== null) return { k, m: level, rule, ...summary, criterion: 0.0 };
    const crit = shrink(d, s.levels, k);
    const best = Math.max(...crit);
    const worst = Math.min(...crit);
    const score = crit.map((c) => (best > worst ? Math.floor(((c - worst) / (best - worst)) * 1e6 + 0.5) : 0));
    const last = s.max_run ? history.slice(-s.max_run).map(([m]) => m) : [];
    const banned = last.length === s.max_run && last.every((m) => m === last[0]) ? last[0] : null;
    const order = s.levels.map((_, i) => i).filter((i) => s.levels[i] !== banned);
    order.sort((a, b) => score[b] - score[a] || a - b);
    const top = order.slice(0, s.pick_among);
    const pick = top[Math.floor(u[u.length - 1] * top.length)];
    return { k, m: s.levels[pick], rule: "adaptive", ...summary, criterion: crit[pick] };
  }

  const api = { choose, posterior, uniforms, trialState };
  if (typeof module !== "undefined" && module.exports) module.exports = api;
  else (root.gait = root.gait || {}).adaptive = api;
})(typeof window !== "undefined" ? window : globalThis);

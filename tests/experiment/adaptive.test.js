// The page's level chooser against the shared vectors that experiment/adaptive.py wrote
// (tests/experiment/make_adaptive_vectors.py): the same level and rule for every history and seed,
// the same posterior summary to 1e-9. Run: node --test tests/experiment/adaptive.test.js
"use strict";
const test = require("node:test");
const assert = require("node:assert/strict");
const fs = require("node:fs");
const path = require("node:path");
const adaptive = require("../../experiment/online/web/adaptive.js");

const vectors = JSON.parse(fs.readFileSync(path.join(__dirname, "adaptive_vectors.json"), "utf8"));

test("the vectors are of the algorithm's first version and cover every rule", () => {
  assert.equal(vectors.algorithm_version, 1);
  const rules = new Set(vectors.cases.map((c) => c.choice.rule));
  assert.deepEqual([...rules].sort(), ["adaptive", "burn_in", "fixed"]);
});

for (const c of vectors.cases) {
  test(c.case, () => {
    const got = adaptive.choose(c.history, c.seed, c.settings);
    assert.equal(got.k, c.choice.k);
    assert.equal(got.rule, c.choice.rule);
    assert.equal(got.m, c.choice.m);
    for (const key of ["lowest_median", "lowest_lo", "lowest_hi", "lowest_at_edge", "criterion"]) {
      const scale = Math.max(1e-12, Math.abs(c.choice[key]));
      assert.ok(Math.abs(got[key] - c.choice[key]) <= 1e-9 * Math.max(1, scale), `${key}: ${got[key]} vs ${c.choice[key]}`);
    }
  });
}

test("a choice takes under 20 ms (median of 50, a generous bound for a loaded machine)", () => {
  const c = vectors.cases.find((v) => v.case.startsWith("default, inside, 40"));
  const times = [];
  for (let i = 0; i < 50; i++) {
    const t = process.hrtime.bigint();
    adaptive.choose(c.history, c.seed, c.settings);
    times.push(Number(process.hrtime.bigint() - t) / 1e6);
  }
  times.sort((a, b) => a - b);
  assert.ok(times[25] < 20, `median ${times[25]} ms`);
});

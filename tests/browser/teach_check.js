// Teaches the room two movements by clicking the dashboard in Debian's headless Chromium
// (puppeteer-core over the DevTools protocol), as a person would: names each performer's
// movement in its card, starts its example (button, or the performer's number key), stops it
// after HOLD_S, does it twice, clicks "train", and then watches how the page labels the
// performers the caller replays next. Reports what it saw as JSON on stdout; says TAUGHT on
// stderr once the node labels with the taught model (the caller then changes the replays).
// usage: node teach_check.js URL SCREENSHOT.png PLAN.json
//   PLAN: {"rounds": [[{"stream", "label"}, ...], ...], "hold_s", "watch": [stream, ...],
//          "watch_s"}
"use strict";
const fs = require("fs");
const puppeteer = require("puppeteer-core");

const sleep = ms => new Promise(r => setTimeout(r, ms));

(async () => {
  const [url, shot, planFile] = process.argv.slice(2);
  const plan = JSON.parse(fs.readFileSync(planFile, "utf8"));
  const browser = await puppeteer.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: ["--no-sandbox", "--disable-gpu", "--window-size=1400,1000"],
  });
  const out = { errors: [], messages: [] };
  // waits (bounded) until fn() in the page is truthy; throws saying what it waited for
  const until = async (page, what, fn, arg, timeoutS = 30) => {
    const end = Date.now() + 1000 * timeoutS;
    while (Date.now() < end) {
      const v = await page.evaluate(fn, arg);
      if (v) return v;
      await sleep(100);
    }
    throw new Error(`waited ${timeoutS} s for ${what}; page says: ` +
      await page.evaluate(() => document.querySelector("#teach-msg").textContent));
  };
  const card = id => `.card[data-performer="${id}"]`;
  try {
    const page = await browser.newPage();
    page.on("pageerror", e => out.errors.push(String(e)));
    page.on("console", m => { if (m.type() === "error") out.errors.push(m.text()); });
    await page.setViewport({ width: 1400, height: 1000 });
    await page.goto(url, { waitUntil: "load", timeout: 20000 });
    await until(page, "the teaching panel", () => !document.querySelector("#teach").hidden);
    // the same page opened without the teaching token watches: no teaching panel, no buttons
    const watcher = await browser.newPage();
    await watcher.goto(url.split("#")[0], { waitUntil: "load", timeout: 20000 });
    await until(watcher, "the watching page's first tick", () => document.querySelector("#conn").dataset.state === "live");
    out.watcher_teach_hidden = await watcher.evaluate(() => document.querySelector("#teach").hidden &&
      [...document.querySelectorAll(".teachrow")].every(r => r.hidden));
    await watcher.close();
    const streams = plan.rounds[0].map(e => e.stream);
    await until(page, "the performers", ids => ids.every(id =>
      document.querySelector(`.card[data-performer="${id}"] .teachrow`)), streams);
    for (const [r, round] of plan.rounds.entries()) {
      for (const [k, e] of round.entries()) {
        const input = `${card(e.stream)} .teach-label`;
        await page.click(input, { clickCount: 3 });
        await page.type(input, e.label);
        if (r === 1 && k === 0) {
          // the key path: the performer's number key, with the focus out of the text field
          const n = await page.evaluate(id => [...document.querySelector("#performers").children]
            .findIndex(c => c.dataset.performer === id) + 1, e.stream);
          await page.click("h1");
          await page.keyboard.press(String(n));
        } else {
          await page.click(`${card(e.stream)} .example`);
        }
      }
      await until(page, "every example to open", ids => ids.every(id =>
        document.querySelector(`.card[data-performer="${id}"] .example`).classList.contains("recording")),
        round.map(e => e.stream));
      await sleep(1000 * plan.hold_s);
      for (const e of round) await page.click(`${card(e.stream)} .example`);
      await until(page, "every example to close", ids => ids.every(id =>
        !document.querySelector(`.card[data-performer="${id}"] .example`).classList.contains("recording")),
        round.map(e => e.stream));
      out.messages.push(await page.evaluate(() => document.querySelector("#teach-msg").textContent));
    }
    out.kept = await page.evaluate(() => document.querySelector("#teach-labels").textContent);
    await page.click("#teach-train");
    out.trained = await until(page, "the taught model", () => {
      const m = document.querySelector("#teach-msg").textContent;
      return m.startsWith("labelling with taught") ? m : "";
    }, null, 30);
    out.status_after_train = await until(page, "the node's status to name the taught model", () => {
      const s = document.querySelector("#status").textContent;
      return s.includes("taught-") ? s : "";
    });
    out.plane_categories = await page.evaluate(() => categories.map(c => c.name));
    console.error("TAUGHT");
    // the caller now replays other performances: how does the page label them?
    await until(page, "the new performers", ids => ids.every(id =>
      document.querySelector(`.card[data-performer="${id}"]`)), plan.watch, 30);
    out.labels = Object.fromEntries(plan.watch.map(id => [id, []]));
    const end = Date.now() + 1000 * plan.watch_s;
    while (Date.now() < end) {
      const now = await page.evaluate(ids => ids.map(id =>
        document.querySelector(`.card[data-performer="${id}"]`).dataset.label || ""), plan.watch);
      plan.watch.forEach((id, k) => { if (now[k]) out.labels[id].push(now[k]); });
      await sleep(200);
    }
    out.bands = await page.evaluate(ids => ids.map(id =>
      Number(document.querySelector(`.card[data-performer="${id}"]`).dataset.bands || 0)), plan.watch);
    await page.screenshot({ path: shot });
    await page.click("#teach-rollback");
    out.rolled_back = await until(page, "the roll back", () => {
      const m = document.querySelector("#teach-msg").textContent;
      return m.startsWith("labelling with cmu_default") ? m : "";
    });
  } finally {
    await browser.close();
  }
  console.log(JSON.stringify(out));
})().catch(e => { console.error(e); process.exit(1); });

// Opens the dashboard in Debian's headless Chromium (puppeteer-core over the DevTools
// protocol; no browser download) and reports what its DOM shows, as JSON on stdout.
// usage: node dashboard_check.js URL SCREENSHOT.png WAIT_S (PERFORMERS=N: the cards waited for)
"use strict";
const puppeteer = require("puppeteer-core");

(async () => {
  const [url, shot, waitS] = process.argv.slice(2);
  const browser = await puppeteer.launch({
    executablePath: process.env.CHROMIUM || "/usr/bin/chromium",
    headless: true,
    args: ["--no-sandbox", "--disable-gpu", "--window-size=1400,900"],
  });
  const out = { errors: [] };
  try {
    const page = await browser.newPage();
    page.on("pageerror", e => out.errors.push(String(e)));
    page.on("console", m => { if (m.type() === "error") out.errors.push(m.text()); });
    await page.setViewport({ width: 1400, height: 900 });
    await page.goto(url, { waitUntil: "load", timeout: 20000 });
    const read = () => page.evaluate(() => ({
      conn: document.querySelector("#conn").dataset.state,
      performers: [...document.querySelectorAll(".card")].map(c => ({
        id: c.dataset.performer, label: c.dataset.label || "", samples: Number(c.dataset.samples || 0),
        ended: c.classList.contains("ended"),
        confidence: c.querySelector(".confidence").textContent,
      })),
      status_rows: document.querySelectorAll("#status tr").length,
      status_text: document.querySelector("#status").textContent,
      plane_canvas: !!document.querySelector("#plane canvas"),
      // teaching needs --control: without it no card nor panel offers it
      teach_shown: [...document.querySelectorAll(".teachrow, #teach")].some(e => e.offsetParent !== null),
    }));
    // (polls until what is checked is there, WAIT_S at most each)
    const poll = async (done) => {
      const end = Date.now() + 1000 * Number(waitS);
      for (let r = await read(); ; r = await read()) {
        if (done(r) || Date.now() >= end) return r;
        await new Promise(res => setTimeout(res, 100));
      }
    };
    out.first = await poll(r => r.performers.length >= Number(process.env.PERFORMERS || 1) &&
                                r.performers.every(p => p.label && p.samples >= 25));  // (~2.5 s of a stream: its window full)
    const before = Object.fromEntries(out.first.performers.map(p => [p.id, p.samples]));
    out.second = await poll(r => r.status_rows >= 5 &&
                                 r.performers.every(p => p.samples > (before[p.id] || 0) + 10));
    await page.screenshot({ path: shot });
    console.error("PHASE1");  // the caller may now restart the dashboard
    // the dashboard may now be restarted by the caller: watch the page reconnect
    out.states = [];
    const until = Date.now() + 1000 * Number(process.env.WATCH_S || 0);
    while (Date.now() < until) {
      const s = await page.evaluate(() => document.querySelector("#conn").dataset.state);
      if (out.states[out.states.length - 1] !== s) {
        out.states.push(s);
        console.error("STATE " + s);  // the caller waits for these
      }
      if (s === "live" && out.states.includes("reconnecting")) {  // back: until every stream ends
        const now = await read();
        if (now.performers.length && now.performers.every(p => p.ended)) break;
      }
      await new Promise(r => setTimeout(r, 100));
    }
    out.last = await read();
    // where the plane wrote the category names (none may overlap another)
    out.names = await page.evaluate(() => JSON.parse(document.querySelector("#plane").dataset.names || "[]"));
    out.plot = await page.evaluate(() => JSON.parse(document.querySelector("#plane").dataset.plot || "{}"));
    // the card of a performer labelled unknown, drawn by the page from a tick given to it
    out.unknown_text = await page.evaluate(() => {
      onTick({ type: "tick", t: 1e6, node_silent_s: 0, samples: {}, status: null,
               performers: [{ stream_id: "zz-unknown", seq: 1, label: "unknown", confidence: 1,
                              runner_up: "walk", raw_label: "unknown", q1: 0, qc: 0, window_fill: 1,
                              capture_time_ns: 0, ended: false, end_reason: "", model: "m",
                              updates: 1, age_s: 0 }] });
      return document.querySelector('.card[data-performer="zz-unknown"] .confidence').textContent;
    });
    // the page against the documented protocol (protocol.md, served with the page): each
    // documented message handled as if the dashboard had sent it
    out.documented = await page.evaluate(async () => {
      const md = await (await fetch("protocol.md")).text();
      const docs = md.split("```json").slice(1).map(b => JSON.parse(b.split("```")[0]));
      const handled = [];
      for (const m of docs) {
        const on = { hello: onHello, tick: onTick, teach: onTeach, categories: onCategories }[m.type];
        if (!on || (m.type === "teach" && !("ok" in m))) continue;  // (page to server)
        on(m);
        handled.push(m.type);
      }
      const card = document.querySelector('.card[data-performer="anna"]');
      return { handled, anna_label: card && card.dataset.label,
               teach_msg: document.querySelector("#teach-msg").textContent,
               categories: categories.map(c => c.name) };
    });
  } finally {
    await browser.close();
  }
  console.log(JSON.stringify(out));
})().catch(e => { console.error(e); process.exit(1); });

// End-to-end test of the `thalweg serve` page in a real browser: Debian's Chromium, headless,
// driven by playwright-core. Starts the server on the demo terrain (THALWEG_BIN, default the
// debug build), clicks a start and a goal, waits for the route, checks the route layer, the
// profile and the metrics, downloads the GeoJSON and parses it, places a threat on the route
// and checks its exposure is reported, and keeps screenshots in artifacts/.
import { test } from 'node:test';
import assert from 'node:assert/strict';
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '..', '..');
const bin = process.env.THALWEG_BIN || path.join(root, 'target', 'debug', 'thalweg');
const artifacts = path.join(here, 'artifacts');
fs.mkdirSync(artifacts, { recursive: true });

function startServer() {
  return new Promise((resolve, reject) => {
    const p = spawn(bin, ['serve', '--bind', '127.0.0.1:0', '--quiet'], { stdio: ['ignore', 'ignore', 'pipe'] });
    let err = '';
    const timer = setTimeout(() => reject(new Error('server did not start in 120 s:\n' + err)), 120000);
    p.stderr.on('data', (d) => {
      err += d;
      const m = err.match(/open (http:\/\/[^/\s]+)\//);
      if (m) { clearTimeout(timer); resolve({ proc: p, url: m[1] }); }
    });
    p.on('exit', (code) => { clearTimeout(timer); reject(new Error('server exited with ' + code + ':\n' + err)); });
  });
}

test('plan a route on the demo terrain in the browser', { timeout: 240000 }, async () => {
  const { proc, url } = await startServer();
  const browser = await chromium.launch({
    executablePath: process.env.CHROMIUM || '/usr/bin/chromium',
    args: ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking', '--enable-unsafe-swiftshader', '--use-angle=swiftshader'],
  });
  try {
    const context = await browser.newContext({ viewport: { width: 1400, height: 900 }, acceptDownloads: true });
    const page = await context.newPage();
    const logs = [];
    page.on('console', (m) => logs.push(m.type() + ': ' + m.text()));
    page.on('pageerror', (e) => logs.push('pageerror: ' + e.message));
    const t0 = Date.now();
    await page.goto(url + '/');
    await page.waitForFunction(() => document.body.dataset.ready === '1', null, { timeout: 60000 });
    await page.waitForFunction(() => window.thalwegMap.loaded() && window.thalwegMap.areTilesLoaded(), null, { timeout: 60000 });
    const tReady = Date.now();
    const status = await (await fetch(url + '/api/status')).json();
    const sug = status.sources[0].suggested;
    assert.ok(sug, 'the demo suggests a start and a goal');
    const px = (ll) => page.evaluate(([lat, lon]) => {
      const p = window.thalwegMap.project([lon, lat]);
      const r = document.getElementById('map').getBoundingClientRect();
      return { x: r.left + p.x, y: r.top + p.y };
    }, ll);
    const a = await px(sug.start), b = await px(sug.goal);
    await page.mouse.click(a.x, a.y);
    await page.mouse.click(b.x, b.y);
    await page.waitForFunction(() => window.thalweg.routes.length > 0 && !window.thalweg.planning, null, { timeout: 60000 });
    const tRoute = Date.now();
    const shown = await page.evaluate(() => {
      const st = window.thalweg, map = window.thalwegMap, r = st.routes[st.selected];
      return {
        error: r.error || null,
        layer: !!map.getLayer('route'),
        segments: r.profile ? r.profile.samples.length - 1 : 0,
        samples: Number(document.getElementById('profile').dataset.samples),
        rows: [...document.querySelectorAll('#metrics tbody tr')].map((tr) => tr.innerText),
        metricsVisible: !document.getElementById('metrics').hidden,
        downloads: !document.getElementById('downloads').hidden,
        mission: document.getElementById('mission').hidden ? '' : document.getElementById('mission').innerText,
      };
    });
    assert.equal(shown.error, null, 'route planned');
    assert.ok(shown.layer, 'route layer present');
    assert.ok(shown.segments > 10, 'route drawn in segments coloured by height above ground');
    assert.ok(shown.samples > 10, 'profile drawn');
    assert.ok(shown.metricsVisible && shown.rows.length === 1 && /hybrid-astar/.test(shown.rows[0]) && /yes/.test(shown.rows[0]), 'metrics row: ' + shown.rows);
    assert.ok(shown.downloads, 'download links shown');
    // The mission line: the reduced mission's waypoints, or why there is none, and the flight time.
    assert.match(shown.mission, /^mission: (\d+ waypoints|not reduced).*flight time \d+ min/, 'mission line: ' + shown.mission);
    // The route is rendered on the map (WebGL, software-rendered here).
    await page.waitForFunction(() => window.thalwegMap.queryRenderedFeatures({ layers: ['route'] }).length > 0, null, { timeout: 30000 });
    // The profile canvas has ink.
    const ink = await page.evaluate(() => {
      const c = document.getElementById('profile');
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      let n = 0;
      for (let i = 3; i < d.length; i += 4) if (d[i] > 0) n++;
      return n;
    });
    assert.ok(ink > 1000, 'profile canvas drawn (' + ink + ' pixels)');
    // Hover on the profile shows the point on the map.
    const box = await page.locator('#profile').boundingBox();
    await page.mouse.move(box.x + box.width * 0.5, box.y + box.height * 0.5);
    await page.waitForSelector('.marker.hover', { timeout: 5000 });
    await page.screenshot({ path: path.join(artifacts, 'page.png') });
    // Download the GeoJSON and parse it.
    const [dl] = await Promise.all([page.waitForEvent('download'), page.click('#downloads a[data-format=geojson]')]);
    const file = await dl.path();
    const gj = JSON.parse(fs.readFileSync(file, 'utf8'));
    assert.equal(gj.type, 'FeatureCollection');
    const route = gj.features.find((f) => f.properties.kind === 'route');
    assert.equal(route.geometry.type, 'LineString');
    assert.ok(route.geometry.coordinates.length > 10);
    assert.equal(route.properties.flyable, true);
    fs.copyFileSync(file, path.join(artifacts, 'route.geojson'));
    // Drag the goal: while it moves the page previews fast routes; on the drop the full plan
    // replaces the preview.
    const fastBodies = [];
    page.on('request', (rq) => {
      if (rq.url().endsWith('/api/plan') && rq.method() === 'POST' && /"quality":"fast"/.test(rq.postData() || '')) fastBodies.push(rq.postData());
    });
    const goalBefore = await page.evaluate(() => window.thalweg.goal.slice());
    const g0 = await px(sug.goal);
    await page.mouse.move(g0.x, g0.y);
    await page.mouse.down();
    for (let i = 1; i <= 12; i++) {
      await page.mouse.move(g0.x - 3 * i, g0.y + 2 * i);
      await page.waitForTimeout(60);
    }
    await page.waitForFunction(() => (window.thalweg.previewsShown || 0) > 0, null, { timeout: 30000 });
    const duringDrag = await page.evaluate(() => ({ preview: !!window.thalweg.routes[0].preview, row: document.querySelector('#metrics tbody tr').innerText }));
    const seqDrop = await page.evaluate(() => window.thalweg.planSeq);
    await page.mouse.up();
    await page.waitForFunction((n) => {
      const st = window.thalweg;
      const r = st.routes[st.selected];
      return st.planSeq > n && !st.planning && r && !r.preview && !r.error;
    }, seqDrop, { timeout: 60000 });
    const dropped = await page.evaluate(() => ({ goal: window.thalweg.goal.slice(), row: document.querySelector('#metrics tbody tr').innerText }));
    assert.ok(fastBodies.length >= 1, 'fast previews requested while dragging: ' + fastBodies.length);
    assert.ok(fastBodies.every((b) => /"reduce_waypoints":false/.test(b)), 'previews skip the mission reduction');
    assert.ok(duringDrag.preview && /preview/.test(duringDrag.row), 'the preview is shown and labelled: ' + duringDrag.row);
    assert.ok(!/preview/.test(dropped.row) && /yes/.test(dropped.row), 'the full plan replaces the preview: ' + dropped.row);
    assert.ok(Math.abs(dropped.goal[0] - goalBefore[0]) + Math.abs(dropped.goal[1] - goalBefore[1]) > 1e-6, 'the goal moved');
    console.log('e2e drag: ' + fastBodies.length + ' fast previews requested');
    // A threat on the route: threat mode, one click; the re-plan reports its exposure.
    const onRoute = await page.evaluate(() => {
      const s = window.thalweg.routes[window.thalweg.selected].profile.samples;
      const p = s[Math.floor(s.length * 0.4)];
      return [p.lat, p.lon];
    });
    const seqBefore = await page.evaluate(() => window.thalweg.planSeq);
    await page.check('input[name=mode][value=threat]');
    const tp = await px(onRoute);
    await page.mouse.click(tp.x, tp.y);
    await page.waitForFunction((n) => {
      const st = window.thalweg;
      if (st.planSeq <= n || st.planning) return false;
      const r = st.routes[st.selected];
      const f = r && r.geojson && r.geojson.features.find((x) => x.properties.kind === 'route');
      return !!(f && f.properties.exposure);
    }, seqBefore, { timeout: 90000 });
    const threat = await page.evaluate(() => {
      const st = window.thalweg, r = st.routes[st.selected];
      const p = r.geojson.features.find((x) => x.properties.kind === 'route').properties;
      return {
        threats: [...document.querySelectorAll('#threat-list .threat-row')].map((d) => d.dataset.threat),
        markers: document.querySelectorAll('.marker.threat').length,
        cell: document.querySelector('#metrics tbody tr td.exposed').innerText,
        summary: document.getElementById('exposure').hidden ? '' : document.getElementById('exposure').innerText,
        exposure: p.exposure,
        seen: Array.isArray(p.seen_by) ? p.seen_by.length : -1,
        coords: r.geojson.features.find((x) => x.properties.kind === 'route').geometry.coordinates.length,
      };
    });
    assert.deepEqual(threat.threats, ['T1'], 'the threat is listed');
    assert.equal(threat.markers, 1, 'one threat marker');
    assert.match(threat.cell, /^\d+\.\d\d km\s+\d+\.\d %$/, 'exposure in the metrics table: ' + threat.cell);
    assert.match(threat.summary, /seen by any threat: .* km/, 'exposure summary: ' + threat.summary);
    assert.match(threat.summary, /T1: /, 'per-threat exposure: ' + threat.summary);
    assert.equal(threat.exposure.per_threat[0].threat, 'T1');
    assert.equal(threat.seen, threat.coords, 'seen_by per route coordinate');
    // The threat's range circle is drawn.
    await page.waitForFunction(() => window.thalwegMap.queryRenderedFeatures({ layers: ['threats-line'] }).length > 0, null, { timeout: 30000 });
    // Raised to a 300 m mast, at exposure weight 0 (the threat-blind route, measured), it sees
    // part of the route: the exposed stretches are drawn.
    await page.fill('#w-exposure', '0');
    const seqMast = await page.evaluate(() => window.thalweg.planSeq);
    await page.fill('#threat-list .threat-h', '300');
    await page.dispatchEvent('#threat-list .threat-h', 'change');
    await page.waitForFunction((n) => {
      const st = window.thalweg;
      if (st.planSeq <= n || st.planning) return false;
      const r = st.routes[st.selected];
      return !!(r && r.geojson && !r.error);
    }, seqMast, { timeout: 90000 });
    const mast = await page.evaluate(() => {
      const st = window.thalweg, r = st.routes[st.selected];
      return r.geojson.features.find((x) => x.properties.kind === 'route').properties.exposure.total.exposed_length_m;
    });
    assert.ok(mast > 0, 'a 300 m mast on the route sees some of it (' + mast + ' m)');
    await page.waitForFunction(() => window.thalwegMap.queryRenderedFeatures({ layers: ['route-exposed'] }).length > 0, null, { timeout: 30000 });
    await page.screenshot({ path: path.join(artifacts, 'page-threat.png') });
    // 3D terrain view with the route.
    await page.click('#view3d');
    await page.waitForTimeout(1500);
    await page.waitForFunction(() => window.thalwegMap.areTilesLoaded(), null, { timeout: 30000 });
    await page.screenshot({ path: path.join(artifacts, 'page-3d.png') });
    const timing = { page_ready_ms: tReady - t0, first_route_ms: tRoute - t0, plan_after_clicks_ms: tRoute - tReady };
    fs.writeFileSync(path.join(artifacts, 'timing.json'), JSON.stringify(timing, null, 2) + '\n');
    console.log('e2e timing: ' + JSON.stringify(timing));
    const errors = logs.filter((l) => l.startsWith('error') || l.startsWith('pageerror'));
    assert.deepEqual(errors, [], 'no errors in the page console');
  } finally {
    await browser.close();
    proc.kill('SIGTERM');
  }
});

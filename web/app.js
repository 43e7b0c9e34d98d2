// thalweg serve: the map page. Plain JS on MapLibre GL JS (vendored); no build step.
(function () {
  'use strict';
  const $ = (id) => document.getElementById(id);
  const PLANNER_COLORS = ['#1f5fd6', '#e0531f', '#7a3fc4', '#0f9a8a', '#c4307a', '#6b6b00'];
  const state = {
    status: null, start: null, goal: null, via: [], noFly: [], drawing: [], threats: [], threatSeq: 0,
    routes: [], selected: 0, planSeq: 0, planning: false, hoverIndex: -1,
    markers: { start: null, goal: null, via: [], vertices: [], threats: [] },
    firstRouteMs: null,
  };
  window.thalweg = state; // for tests and the console

  function setMessage(text) {
    const m = $('message');
    m.hidden = !text;
    m.textContent = text || '';
  }

  // `onDrag` (optional) is called while the marker moves; `onMove` when it is dropped.
  function makeMarker(cls, lngLat, onMove, onDelete, onDrag) {
    const el = document.createElement('div');
    el.className = 'marker ' + cls;
    const mk = new maplibregl.Marker({ element: el, draggable: !!onMove }).setLngLat(lngLat).addTo(map);
    if (onMove) mk.on('dragend', () => onMove(mk.getLngLat()));
    if (onDrag) mk.on('drag', () => onDrag(mk.getLngLat()));
    if (onDelete) el.addEventListener('contextmenu', (e) => { e.preventDefault(); e.stopPropagation(); onDelete(); });
    return mk;
  }

  // ---------------------------------------------------------------- map
  const map = new maplibregl.Map({
    container: 'map',
    style: { version: 8, sources: {}, layers: [{ id: 'bg', type: 'background', paint: { 'background-color': '#dde3e8' } }] },
    center: [0, 0], zoom: 1, attributionControl: false, maxPitch: 80,
  });
  window.thalwegMap = map;
  map.addControl(new maplibregl.NavigationControl({ visualizePitch: true }), 'top-right');
  map.addControl(new maplibregl.ScaleControl({ unit: 'metric' }), 'bottom-left');

  function addBaseLayers(st) {
    const b = st.sources.map((s) => s.bounds);
    const bounds = [
      Math.min(...b.map((x) => x[1])), Math.min(...b.map((x) => x[0])),
      Math.max(...b.map((x) => x[3])), Math.max(...b.map((x) => x[2])),
    ];
    const cell = Math.min(...st.sources.map((s) => s.native_cell_size_m || s.cell_size_m));
    // Deepest useful zoom: a tile pixel about a quarter of a cell (at the equator).
    const maxzoom = Math.max(8, Math.min(18, Math.round(Math.log2(156543 / (cell / 4)))));
    for (const kind of ['relief', 'hillshade']) {
      map.addSource(kind, { type: 'raster', tiles: [location.origin + '/tiles/' + kind + '/{z}/{x}/{y}.png'], tileSize: 256, bounds, maxzoom });
    }
    map.addSource('dem', { type: 'raster-dem', tiles: [location.origin + '/tiles/terrain/{z}/{x}/{y}.png'], tileSize: 256, encoding: 'terrarium', bounds, maxzoom: Math.min(maxzoom, 15) });
    map.addLayer({ id: 'relief', type: 'raster', source: 'relief' });
    map.addLayer({ id: 'hillshade', type: 'raster', source: 'hillshade', layout: { visibility: 'none' } });
    map.addSource('valleys', { type: 'geojson', data: { type: 'FeatureCollection', features: [] } });
    map.addLayer({ id: 'valleys', type: 'circle', source: 'valleys', paint: { 'circle-radius': ['interpolate', ['linear'], ['zoom'], 8, 0.6, 14, 2.5], 'circle-color': '#1a6fb0', 'circle-opacity': 0.55 } });
    map.addSource('nofly', { type: 'geojson', data: { type: 'FeatureCollection', features: [] } });
    map.addLayer({ id: 'nofly-fill', type: 'fill', source: 'nofly', paint: { 'fill-color': '#a01060', 'fill-opacity': 0.25 } });
    map.addLayer({ id: 'nofly-line', type: 'line', source: 'nofly', paint: { 'line-color': '#a01060', 'line-width': 2 } });
    map.addSource('threats', { type: 'geojson', data: { type: 'FeatureCollection', features: [] } });
    map.addLayer({ id: 'threats-fill', type: 'fill', source: 'threats', paint: { 'fill-color': '#e010a0', 'fill-opacity': 0.07 } });
    map.addLayer({ id: 'threats-line', type: 'line', source: 'threats', paint: { 'line-color': '#e010a0', 'line-width': 1.5, 'line-dasharray': [3, 2] } });
    map.addSource('others', { type: 'geojson', data: { type: 'FeatureCollection', features: [] } });
    map.addLayer({ id: 'route-others', type: 'line', source: 'others', paint: { 'line-color': ['get', 'color'], 'line-width': 3, 'line-opacity': 0.85, 'line-dasharray': [2, 1] } });
    map.addSource('route', { type: 'geojson', data: { type: 'FeatureCollection', features: [] } });
    map.addLayer({ id: 'route-casing', type: 'line', source: 'route', layout: { 'line-cap': 'round', 'line-join': 'round' }, paint: { 'line-color': '#fff', 'line-width': 7 } });
    map.addLayer({
      id: 'route', type: 'line', source: 'route', layout: { 'line-cap': 'round', 'line-join': 'round' },
      paint: { 'line-width': 4, 'line-color': ['interpolate', ['linear'], ['get', 'agl'], 0, '#d7191c', 50, '#fdae61', 150, '#a6d96a', 400, '#1a9641', 1000, '#2b83ba'] },
    });
    // Stretches of the selected route a threat sees, over the route.
    map.addSource('exposed', { type: 'geojson', data: { type: 'FeatureCollection', features: [] } });
    map.addLayer({ id: 'route-exposed', type: 'line', source: 'exposed', layout: { 'line-cap': 'butt' }, paint: { 'line-color': '#e010a0', 'line-width': 4, 'line-dasharray': [1.2, 0.8] } });
    map.fitBounds([[bounds[0], bounds[1]], [bounds[2], bounds[3]]], { padding: 20, duration: 0 });
  }

  async function loadValleys() {
    try {
      const r = await fetch('/api/valleys');
      if (r.ok) map.getSource('valleys').setData(await r.json());
    } catch (e) { /* the map works without them */ }
  }

  // ---------------------------------------------------------------- inputs
  function mode() { return document.querySelector('input[name=mode]:checked').value; }

  function refreshNoFly() {
    const feats = state.noFly.map((ring) => ({ type: 'Feature', properties: {}, geometry: { type: 'Polygon', coordinates: [[...ring, ring[0]]] } }));
    if (state.drawing.length >= 2) {
      feats.push({ type: 'Feature', properties: {}, geometry: { type: 'LineString', coordinates: state.drawing } });
    }
    map.getSource('nofly').setData({ type: 'FeatureCollection', features: feats });
    state.markers.vertices.forEach((m) => m.remove());
    state.markers.vertices = [];
    state.noFly.forEach((ring, pi) => ring.forEach((v, vi) => {
      state.markers.vertices.push(makeMarker('vertex', v,
        (ll) => { ring[vi] = [ll.lng, ll.lat]; refreshNoFly(); changed(); },
        () => { ring.splice(vi, 1); if (ring.length < 3) state.noFly.splice(pi, 1); refreshNoFly(); changed(); }));
    }));
    state.drawing.forEach((v, vi) => {
      state.markers.vertices.push(makeMarker('vertex', v, (ll) => { state.drawing[vi] = [ll.lng, ll.lat]; refreshNoFly(); },
        () => { state.drawing.splice(vi, 1); refreshNoFly(); }));
    });
  }

  function refreshVia() {
    state.markers.via.forEach((m) => m.remove());
    state.markers.via = state.via.map((v, i) => makeMarker('via', v,
      (ll) => { state.via[i] = [ll.lng, ll.lat]; changed(); },
      () => { state.via.splice(i, 1); refreshVia(); changed(); },
      (ll) => { state.via[i] = [ll.lng, ll.lat]; preview(); }));
  }

  // A circle of `km` around [lng, lat] (spherical, 72 vertices) as a GeoJSON ring.
  function circle(lng, lat, km) {
    const ring = [], R = 6371.0088, d = km / R, la = lat * Math.PI / 180, lo = lng * Math.PI / 180;
    for (let k = 0; k <= 72; k++) {
      const b = (k / 72) * 2 * Math.PI;
      const la2 = Math.asin(Math.sin(la) * Math.cos(d) + Math.cos(la) * Math.sin(d) * Math.cos(b));
      const lo2 = lo + Math.atan2(Math.sin(b) * Math.sin(d) * Math.cos(la), Math.cos(d) - Math.sin(la) * Math.sin(la2));
      ring.push([lo2 * 180 / Math.PI, la2 * 180 / Math.PI]);
    }
    return ring;
  }

  function refreshThreats() {
    map.getSource('threats').setData({
      type: 'FeatureCollection',
      features: state.threats.map((t) => ({ type: 'Feature', properties: { name: t.name }, geometry: { type: 'Polygon', coordinates: [circle(t.lng, t.lat, t.range)] } })),
    });
    state.markers.threats.forEach((m) => m.remove());
    state.markers.threats = state.threats.map((t, i) => {
      const mk = makeMarker('threat', [t.lng, t.lat],
        (ll) => { t.lng = ll.lng; t.lat = ll.lat; refreshThreats(); changed(); },
        () => { state.threats.splice(i, 1); refreshThreats(); changed(); });
      mk.getElement().title = t.name + ': ' + t.height + ' m above ground, ' + t.range + ' km';
      return mk;
    });
    const list = $('threat-list');
    list.innerHTML = '';
    if (!state.threats.length) {
      list.innerHTML = 'none: choose <i>threat</i> and click the map';
      return;
    }
    state.threats.forEach((t, i) => {
      const row = document.createElement('div');
      row.className = 'threat-row';
      row.dataset.threat = t.name;
      row.innerHTML = '<b></b><label>h <input class="threat-h" type="number" min="0" max="20000" step="5"> m</label>' +
        '<label>r <input class="threat-r" type="number" min="0.1" max="1000" step="1"> km</label><button type="button" title="remove">×</button>';
      row.querySelector('b').textContent = t.name;
      const h = row.querySelector('.threat-h'), r = row.querySelector('.threat-r');
      h.value = t.height; r.value = t.range;
      h.onchange = () => { const v = parseFloat(h.value); if (Number.isFinite(v) && v >= 0) { t.height = v; refreshThreats(); changed(); } };
      r.onchange = () => { const v = parseFloat(r.value); if (Number.isFinite(v) && v > 0) { t.range = v; refreshThreats(); changed(); } };
      row.querySelector('button').onclick = () => { state.threats.splice(i, 1); refreshThreats(); changed(); };
      list.appendChild(row);
    });
  }

  function setEnd(which, lngLat) {
    state[which] = [lngLat.lng, lngLat.lat];
    if (state.markers[which]) state.markers[which].setLngLat(lngLat);
    else {
      state.markers[which] = makeMarker(which, lngLat, (ll) => { state[which] = [ll.lng, ll.lat]; changed(); }, null,
        (ll) => { state[which] = [ll.lng, ll.lat]; preview(); });
    }
  }

  map.on('click', (e) => {
    const m = mode();
    if (m === 'start' || m === 'goal') {
      setEnd(m, e.lngLat);
      // After the start, the next click sets the goal.
      if (m === 'start' && !state.goal) document.querySelector('input[name=mode][value=goal]').checked = true;
      changed();
    } else if (m === 'threat') {
      state.threats.push({ name: 'T' + (++state.threatSeq), lng: e.lngLat.lng, lat: e.lngLat.lat, height: 10, range: 10 });
      refreshThreats();
      changed();
    } else if (m === 'via') {
      state.via.push([e.lngLat.lng, e.lngLat.lat]);
      refreshVia();
      changed();
    } else {
      state.drawing.push([e.lngLat.lng, e.lngLat.lat]);
      refreshNoFly();
    }
  });
  map.on('dblclick', (e) => { if (mode() === 'nofly') { e.preventDefault(); closePolygon(); } });

  function closePolygon() {
    if (state.drawing.length >= 3) {
      state.noFly.push(state.drawing);
      state.drawing = [];
      refreshNoFly();
      changed();
    } else {
      setMessage('a no-fly polygon needs at least 3 vertices');
    }
  }
  $('close-nofly').onclick = closePolygon;
  $('clear').onclick = () => {
    for (const w of ['start', 'goal']) { if (state.markers[w]) state.markers[w].remove(); state.markers[w] = null; state[w] = null; }
    state.via = []; state.noFly = []; state.drawing = []; state.threats = []; refreshVia(); refreshNoFly(); refreshThreats();
    document.querySelector('input[name=mode][value=start]').checked = true;
  };

  function aircraft() {
    const num = (id) => parseFloat($(id).value);
    return {
      airspeed_mps: num('ac-airspeed'), min_turn_radius_m: num('ac-radius'),
      max_climb_deg: num('ac-climb'), max_dive_deg: num('ac-dive'), safety_margin_m: num('ac-margin'),
    };
  }
  function planners() {
    return [...document.querySelectorAll('#planners input:checked')].map((i) => i.value);
  }
  document.querySelectorAll('#panel input[type=number]').forEach((i) => i.addEventListener('change', changed));
  $('avoid').addEventListener('change', changed);

  let timer = null;
  function changed() {
    cancelPreview();
    if (!$('auto').checked) return;
    clearTimeout(timer);
    timer = setTimeout(plan, 150);
  }
  $('plan').onclick = plan;

  // ---------------------------------------------------------------- planning
  async function planOne(name, body, seq) {
    const t0 = performance.now();
    const r = await fetch('/api/plan', { method: 'POST', headers: { 'content-type': 'application/json' }, body: JSON.stringify({ ...body, planner: name }) });
    if (!r.ok) {
      let msg = r.status + '';
      try { msg = (await r.json()).error; } catch (e) { /* keep the status */ }
      return { name, error: msg, status: r.status };
    }
    const geojson = await r.json();
    const id = r.headers.get('x-route-id');
    const pr = await fetch('/api/routes/' + id + '/profile');
    const profile = pr.ok ? await pr.json() : null;
    return { name, id, geojson, profile, ms: performance.now() - t0, seq };
  }

  // The plan request for the current points, aircraft and threats.
  function requestBody() {
    const body = {
      start: [state.start[1], state.start[0]], goal: [state.goal[1], state.goal[0]],
      via: state.via.map((v) => [v[1], v[0]]),
      no_fly: state.noFly.map((ring) => ring.map((v) => [v[1], v[0]])),
      aircraft: aircraft(),
    };
    if (state.threats.length) {
      body.threats = state.threats.map((t) => ({ position: [t.lat, t.lng], height_agl_m: t.height, range_km: t.range, name: t.name }));
      const w = parseFloat($('w-exposure').value);
      if (Number.isFinite(w)) body.w_exposure = w;
      body.avoid_detection = $('avoid').checked;
    }
    return body;
  }

  // Live preview while a start, goal or via-point is dragged: the `fast` Hybrid A* route (the
  // first inflated search, no improvement), one request at a time and at most one every
  // PREVIEW_MS; dropping the point runs the full plan, whose answer replaces the preview. A
  // preview never shows an error (the full plan reports it) and is dropped once a newer plan
  // or preview has started.
  const PREVIEW_MS = 120;
  const pv = { busy: false, again: false, last: 0, timer: null };
  // Drops a waiting preview (a drop or any other change plans in full instead).
  function cancelPreview() {
    pv.again = false;
    if (pv.timer) { clearTimeout(pv.timer); pv.timer = null; }
  }
  function preview() {
    if (!$('auto').checked || !state.start || !state.goal || !planners().includes('hybrid-astar')) return;
    if (pv.busy) { pv.again = true; return; }
    const wait = pv.last + PREVIEW_MS - performance.now();
    if (wait > 0) {
      if (!pv.timer) pv.timer = setTimeout(() => { pv.timer = null; preview(); }, wait);
      return;
    }
    pv.busy = true;
    pv.again = false;
    pv.last = performance.now();
    const seq = ++state.planSeq;
    state.previews = (state.previews || 0) + 1;
    planOne('hybrid-astar', { ...requestBody(), quality: 'fast', reduce_waypoints: false }, seq)
      .then((r) => {
        if (seq !== state.planSeq || r.error) return;
        r.preview = true;
        state.routes = [r];
        state.selected = 0;
        state.previewsShown = (state.previewsShown || 0) + 1;
        showRoutes();
      })
      .catch(() => { /* the full plan on drop reports problems */ })
      .finally(() => {
        pv.busy = false;
        if (pv.again) preview();
      });
  }

  async function plan() {
    if (!state.start || !state.goal) { setMessage('click the map to set a start and a goal'); return; }
    const names = planners();
    if (!names.length) { setMessage('choose at least one planner'); return; }
    cancelPreview();
    const seq = ++state.planSeq;
    const body = requestBody();
    state.planning = true;
    $('progress').hidden = false;
    const t0 = performance.now();
    const tick = setInterval(() => { $('progress-text').textContent = 'planning ' + names.join(', ') + '… ' + ((performance.now() - t0) / 1000).toFixed(1) + ' s'; }, 100);
    try {
      const results = await Promise.all(names.map((n) => planOne(n, body, seq).catch((e) => ({ name: n, error: String(e) }))));
      if (seq !== state.planSeq) return; // a newer plan superseded this one
      const ok = results.filter((r) => !r.error);
      const errs = results.filter((r) => r.error).map((r) => r.name + ': ' + r.error);
      setMessage(errs.join('\n'));
      if (ok.length) {
        state.routes = results;
        state.selected = results.indexOf(ok[0]);
        if (state.firstRouteMs === null) state.firstRouteMs = performance.now();
        showRoutes();
      }
    } finally {
      if (seq === state.planSeq) {
        clearInterval(tick);
        state.planning = false;
        $('progress').hidden = true;
      } else {
        clearInterval(tick);
      }
    }
  }

  function routeFeature(r) {
    return r.geojson.features.find((f) => f.properties.kind === 'route');
  }

  function showRoutes() {
    const sel = state.routes[state.selected];
    // Selected route: one segment per profile sample pair, coloured by height above ground.
    const feats = [];
    if (sel && sel.profile) {
      const s = sel.profile.samples;
      for (let i = 0; i + 1 < s.length; i++) {
        feats.push({ type: 'Feature', properties: { agl: (s[i].agl_m + s[i + 1].agl_m) / 2 }, geometry: { type: 'LineString', coordinates: [[s[i].lon, s[i].lat], [s[i + 1].lon, s[i + 1].lat]] } });
      }
    }
    map.getSource('route').setData({ type: 'FeatureCollection', features: feats });
    // Exposed stretches: consecutive coordinates both seen by some threat.
    const exposed = [];
    const rf = sel && !sel.error ? routeFeature(sel) : null;
    if (rf && Array.isArray(rf.properties.seen_by)) {
      const c = rf.geometry.coordinates, seen = rf.properties.seen_by;
      let run = [];
      for (let i = 0; i < c.length; i++) {
        if (seen[i] > 0) run.push([c[i][0], c[i][1]]);
        else { if (run.length >= 2) exposed.push(run); run = []; }
      }
      if (run.length >= 2) exposed.push(run);
    }
    map.getSource('exposed').setData({ type: 'FeatureCollection', features: exposed.map((line) => ({ type: 'Feature', properties: {}, geometry: { type: 'LineString', coordinates: line } })) });
    const others = [];
    state.routes.forEach((r, i) => {
      if (i === state.selected || r.error) return;
      const f = routeFeature(r);
      others.push({ type: 'Feature', properties: { color: PLANNER_COLORS[i % PLANNER_COLORS.length] }, geometry: { type: 'LineString', coordinates: f.geometry.coordinates.map((c) => [c[0], c[1]]) } });
    });
    map.getSource('others').setData({ type: 'FeatureCollection', features: others });
    // Metrics table (planner comparison).
    const tb = $('metrics').querySelector('tbody');
    tb.innerHTML = '';
    state.routes.forEach((r, i) => {
      const tr = document.createElement('tr');
      tr.dataset.planner = r.name;
      if (i === state.selected) tr.className = 'selected';
      const sw = '<span class="swatch" style="background:' + PLANNER_COLORS[i % PLANNER_COLORS.length] + '"></span>';
      if (r.error) {
        tr.innerHTML = '<td>' + sw + r.name + '</td><td colspan="7" class="muted">' + (r.status === 422 ? 'no route' : 'error') + '</td>';
      } else {
        const p = routeFeature(r).properties;
        const f1 = (v, d) => (v === null || v === undefined ? '–' : v.toFixed(d));
        const label = r.preview ? r.name + ' <span class="small muted">(preview)</span>' : r.name;
        tr.innerHTML = '<td>' + sw + label + '</td><td>' + f1(p.length_m / 1000, 2) + '</td><td>' + f1(p.mean_agl_m, 0) + '</td><td>' + f1(p.min_clearance_m, 0) +
          '</td><td>' + f1(p.valley_deviation_m, 0) + '</td><td class="exposed">' + exposedText(p.exposure) + '</td><td>' + f1(r.ms, 0) + '</td><td>' + (p.flyable ? 'yes' : 'NO') + '</td>';
        tr.onclick = () => { state.selected = i; showRoutes(); };
      }
      tb.appendChild(tr);
    });
    $('metrics').hidden = false;
    showExposure(rf ? rf.properties.exposure : null);
    showMission(sel && !sel.error ? rf.properties : null);
    if (sel && !sel.error) {
      $('downloads').hidden = false;
      const props = rf.properties;
      document.querySelectorAll('#downloads a').forEach((a) => {
        // Autopilot missions only with a reduced mission (the server refuses them otherwise).
        if (a.dataset.mission !== undefined && !props.mission) {
          a.removeAttribute('href');
          a.classList.add('disabled');
          a.title = 'no mission: ' + (props.mission_error || 'not reduced');
        } else {
          a.href = '/api/routes/' + sel.id + '/' + a.dataset.format;
          a.classList.remove('disabled');
          a.title = '';
        }
      });
    }
    drawProfile();
  }

  // The selected route's mission: waypoints after reduction and their guarantee, flight time.
  function showMission(p) {
    const box = $('mission');
    if (!p) { box.hidden = true; box.textContent = ''; return; }
    const t = p.flight_time_s;
    const time = Number.isFinite(t) ? Math.floor(t / 60) + ' min ' + String(Math.round(t % 60)).padStart(2, '0') + ' s' : '–';
    const m = p.mission;
    box.textContent = m
      ? 'mission: ' + m.waypoints + ' waypoints (' + m.waypoints_per_100km.toFixed(0) + ' per 100 km), fly-by turns at ' + m.turn_radius_m.toFixed(0) +
        ' m within ' + m.max_horizontal_deviation_m.toFixed(1) + ' m of the route (tolerance ' + m.tolerance_m + ' m); flight time ' + time
      : 'mission: not reduced' + (p.mission_error ? ' (' + p.mission_error + ')' : '') + '; flight time ' + time;
    box.hidden = false;
  }

  // Exposed length (km) and fraction of a route's exposure metrics, '–' without threats.
  function exposedText(e) {
    if (!e || !e.total || e.total.exposed_length_m === null) return '–';
    return (e.total.exposed_length_m / 1000).toFixed(2) + ' km<br><span class="small">' + (100 * e.total.exposed_fraction).toFixed(1) + ' %</span>';
  }

  function showExposure(e) {
    const box = $('exposure');
    if (!e || !e.total) { box.hidden = true; box.innerHTML = ''; return; }
    const line = (t, cls) => {
      const d = document.createElement('div');
      if (cls) d.className = cls;
      const s = t.longest_exposure_s === null ? '–' : t.longest_exposure_s.toFixed(0);
      d.textContent = (t.threat === 'all' ? 'seen by any threat' : t.threat) + ': ' + (t.exposed_length_m / 1000).toFixed(2) + ' km, ' +
        (100 * t.exposed_fraction).toFixed(1) + ' % of the route, longest ' + s + ' s';
      return d;
    };
    box.innerHTML = '';
    box.appendChild(line(e.total, 'total'));
    e.per_threat.forEach((t) => box.appendChild(line(t)));
    box.hidden = false;
  }

  // ---------------------------------------------------------------- profile chart
  const canvas = $('profile');
  let chart = null; // scales of the last drawing
  function drawProfile() {
    const dpr = window.devicePixelRatio || 1;
    const W = canvas.clientWidth, H = canvas.clientHeight;
    canvas.width = W * dpr; canvas.height = H * dpr;
    const g = canvas.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    g.clearRect(0, 0, W, H);
    const sel = state.routes[state.selected];
    if (!sel || !sel.profile) { chart = null; canvas.dataset.samples = '0'; return; }
    const s = sel.profile.samples, margin = sel.profile.safety_margin_m;
    const L = 48, R = 10, T = 10, B = 22;
    const smax = s[s.length - 1].s_m || 1;
    let zmin = Infinity, zmax = -Infinity;
    for (const p of s) { zmin = Math.min(zmin, p.terrain_m); zmax = Math.max(zmax, p.alt_msl_m, p.terrain_m + margin); }
    const pad = (zmax - zmin) * 0.08 + 1; zmin -= pad; zmax += pad;
    const X = (v) => L + (v / smax) * (W - L - R);
    const Y = (z) => T + (1 - (z - zmin) / (zmax - zmin)) * (H - T - B);
    chart = { X, Y, L, R, W, H, T, B, smax, s };
    canvas.dataset.samples = String(s.length);
    // terrain
    g.beginPath(); g.moveTo(X(0), Y(zmin));
    s.forEach((p) => g.lineTo(X(p.s_m), Y(p.terrain_m)));
    g.lineTo(X(smax), Y(zmin)); g.closePath(); g.fillStyle = '#a88a6a'; g.fill();
    // clearance band: terrain .. terrain + margin
    g.beginPath();
    s.forEach((p, i) => (i ? g.lineTo : g.moveTo).call(g, X(p.s_m), Y(p.terrain_m + margin)));
    for (let i = s.length - 1; i >= 0; i--) g.lineTo(X(s[i].s_m), Y(s[i].terrain_m));
    g.closePath(); g.fillStyle = 'rgba(230, 80, 60, .35)'; g.fill();
    // altitude
    g.beginPath();
    s.forEach((p, i) => (i ? g.lineTo : g.moveTo).call(g, X(p.s_m), Y(p.alt_msl_m)));
    g.strokeStyle = '#1f5fd6'; g.lineWidth = 2; g.stroke();
    // where a threat sees the aircraft
    if (s.some((p) => p.seen_by > 0)) {
      g.strokeStyle = '#e010a0'; g.lineWidth = 3;
      for (let i = 0; i + 1 < s.length; i++) {
        if (s[i].seen_by > 0 && s[i + 1].seen_by > 0) {
          g.beginPath(); g.moveTo(X(s[i].s_m), Y(s[i].alt_msl_m)); g.lineTo(X(s[i + 1].s_m), Y(s[i + 1].alt_msl_m)); g.stroke();
        }
      }
    }
    // axes
    g.fillStyle = '#444'; g.font = '11px system-ui'; g.strokeStyle = '#ccc'; g.lineWidth = 1;
    for (let k = 0; k <= 4; k++) {
      const z = zmin + (k / 4) * (zmax - zmin);
      g.beginPath(); g.moveTo(L, Y(z)); g.lineTo(W - R, Y(z)); g.stroke();
      g.fillText(z.toFixed(0) + ' m', 2, Y(z) + 4);
    }
    for (let k = 0; k <= 5; k++) {
      const v = (k / 5) * smax;
      g.fillText((v / 1000).toFixed(1) + ' km', X(v) - 14, H - 6);
    }
    if (state.hoverIndex >= 0 && state.hoverIndex < s.length) {
      const p = s[state.hoverIndex];
      g.strokeStyle = '#111'; g.beginPath(); g.moveTo(X(p.s_m), T); g.lineTo(X(p.s_m), H - B); g.stroke();
      g.fillStyle = '#111';
      g.fillText('alt ' + p.alt_msl_m.toFixed(0) + ' m, AGL ' + p.agl_m.toFixed(0) + ' m', Math.min(X(p.s_m) + 4, W - 150), T + 12);
    }
  }
  window.addEventListener('resize', drawProfile);

  let hoverMarker = null;
  function setHover(i) {
    state.hoverIndex = i;
    const sel = state.routes[state.selected];
    if (i < 0 || !sel || !sel.profile) {
      if (hoverMarker) { hoverMarker.remove(); hoverMarker = null; }
    } else {
      const p = sel.profile.samples[i];
      if (!hoverMarker) {
        const el = document.createElement('div'); el.className = 'marker hover';
        hoverMarker = new maplibregl.Marker({ element: el }).setLngLat([p.lon, p.lat]).addTo(map);
      } else hoverMarker.setLngLat([p.lon, p.lat]);
    }
    drawProfile();
  }
  canvas.addEventListener('mousemove', (e) => {
    if (!chart) return;
    const rect = canvas.getBoundingClientRect();
    const v = ((e.clientX - rect.left - chart.L) / (chart.W - chart.L - chart.R)) * chart.smax;
    let best = 0;
    chart.s.forEach((p, i) => { if (Math.abs(p.s_m - v) < Math.abs(chart.s[best].s_m - v)) best = i; });
    setHover(best);
  });
  canvas.addEventListener('mouseleave', () => setHover(-1));
  map.on('mousemove', 'route', (e) => {
    const sel = state.routes[state.selected];
    if (!sel || !sel.profile) return;
    const pt = map.project(e.lngLat);
    let best = -1, bd = Infinity;
    sel.profile.samples.forEach((p, i) => {
      const q = map.project([p.lon, p.lat]);
      const d = (q.x - pt.x) ** 2 + (q.y - pt.y) ** 2;
      if (d < bd) { bd = d; best = i; }
    });
    setHover(best);
  });
  map.on('mouseleave', 'route', () => setHover(-1));

  // ---------------------------------------------------------------- view toggles
  $('view3d').onchange = (e) => {
    if (e.target.checked) {
      map.setTerrain({ source: 'dem', exaggeration: 1.5 });
      map.easeTo({ pitch: 60, duration: 600 });
    } else {
      map.setTerrain(null);
      map.easeTo({ pitch: 0, duration: 600 });
    }
  };
  $('show-valleys').onchange = (e) => map.setLayoutProperty('valleys', 'visibility', e.target.checked ? 'visible' : 'none');
  $('basemap').onchange = (e) => {
    map.setLayoutProperty('relief', 'visibility', e.target.value === 'relief' ? 'visible' : 'none');
    map.setLayoutProperty('hillshade', 'visibility', e.target.value === 'hillshade' ? 'visible' : 'none');
  };

  // ---------------------------------------------------------------- start
  map.on('load', async () => {
    try {
      const r = await fetch('/api/status');
      const st = await r.json();
      state.status = st;
      const box = $('planners');
      st.planners.forEach((p, i) => {
        const l = document.createElement('label');
        l.innerHTML = '<input type="checkbox" value="' + p + '"' + (i === 0 ? ' checked' : '') + '> ' + p;
        l.querySelector('input').addEventListener('change', changed);
        box.appendChild(l);
      });
      $('source').textContent = st.sources.map((s) => s.name + ': ' + s.size[0] + '×' + s.size[1] + ' cells of ' + s.cell_size_m.toFixed(0) + ' m, ' + s.valley_points + ' valley points').join('; ');
      addBaseLayers(st);
      loadValleys();
      document.body.dataset.ready = '1';
    } catch (e) {
      setMessage('cannot reach the server: ' + e);
    }
  });
})();

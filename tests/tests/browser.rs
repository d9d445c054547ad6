//! The browser UI in headless Chromium (Debian's `chromium` and `chromium-driver`), driven
//! through WebDriver against a real `waylinkd` with three robots: `emu` (emulated, 10 times
//! real time), `second` (emulated, standing elsewhere on the arena) and `far` (an emulator
//! process on TCP, killed and restarted to cut the link). The page is tried at 390×844,
//! 1280×800 and 1920×1080; at each size, in one pass, every item of the operator UI:
//!
//! 1. the layout: the arena usable, the toolbars wrapped inside the width, help reachable, the
//!    charts inside their row;
//! 2. an import error still shown 3 s after it appeared (through status updates), gone at the
//!    next edit; a planner refusal kept the same way;
//! 3. the arena outline fitted on first load; obstacles numbered, with their clearance; one
//!    selected on the canvas and deleted;
//! 4. the edit marked "modified, not uploaded" against the robot's mission, no re-zoom on upload;
//! 5. the distance to the mission's start and "Start from the robot"; Plan from the robot;
//! 6. charts over run-relative time, series toggles, hover values, zoom;
//! 7. a run shown over the dimmed trail with both metrics, replayed with the scrubber, cleared;
//! 8. during an outage the last known state with its age, keys as their buttons, old errors
//!    cleared on reconnect, the trail broken across the robot's reboot;
//! 9. the waypoint table (a waypoint edited there moves on the canvas), insert, delete,
//!    reorder, length and duration, progress while running, nudging, the empty-arena hint;
//! 10. every robot drawn at once, one picked by clicking it;
//! 11. an axe-core audit with no critical or serious violation, names and focus rings;
//! 12. no error in the page, and one render per status message.
//!
//! Screenshots of each viewport go to `target/browser-screenshots/`. Without Chromium, or
//! without axe-core (both installed by `scripts/install-test-deps.sh`), the test says so and
//! passes, except in CI (`CI=true`), where that is a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
use fantoccini::key::Key;
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{Value, json};
use waylink_e2e::*;

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
const VIEWPORTS: [(u32, u32); 3] = [(390, 844), (1280, 800), (1920, 1080)];
/// How long a message must stay, s.
const MESSAGE_KEPT_S: u64 = 3;

fn browser_available() -> bool {
    let found = Path::new(CHROMIUM).exists() && Path::new(CHROMEDRIVER).exists();
    if !found {
        missing(
            "Chromium or chromedriver is missing (run scripts/install-test-deps.sh): browser tests NOT RUN",
        );
    }
    found
}

/// axe-core's script, installed by scripts/install-test-deps.sh.
fn axe_source() -> Option<String> {
    let path = repo_target().join("test-deps/node_modules/axe-core/axe.min.js");
    let source = std::fs::read_to_string(&path).ok();
    if source.is_none() {
        missing("axe-core is missing (run scripts/install-test-deps.sh): browser tests NOT RUN");
    }
    source
}

/// The page under test, with what the helpers need.
struct Page {
    client: Client,
    daemon: Daemon,
    shots: PathBuf,
    prefix: String,
    axe: String,
}

impl Page {
    async fn js(&self, script: &str) -> Value {
        self.client
            .execute(script, vec![])
            .await
            .unwrap_or_else(|e| panic!("{script}: {e}"))
    }

    /// Polls `script` until `pred` holds, within `secs`; answers the value.
    async fn wait_js(
        &self,
        script: &str,
        secs: u64,
        what: &str,
        pred: impl Fn(&Value) -> bool,
    ) -> Value {
        let deadline = Instant::now() + Duration::from_secs(secs);
        loop {
            let value = self.js(script).await;
            if pred(&value) {
                return value;
            }
            assert!(
                Instant::now() < deadline,
                "{}: {what}: `{script}` still gives {value} after {secs} s",
                self.prefix
            );
            tokio::time::sleep(Duration::from_millis(50)).await;
        }
    }

    async fn text(&self, css: &str) -> String {
        let script = format!("return document.querySelector({css:?}).textContent");
        self.js(&script)
            .await
            .as_str()
            .unwrap_or_default()
            .to_string()
    }

    async fn wait_text(
        &self,
        css: &str,
        secs: u64,
        what: &str,
        pred: impl Fn(&str) -> bool,
    ) -> String {
        let script = format!("return document.querySelector({css:?}).textContent");
        let value = self
            .wait_js(&script, secs, what, |v| v.as_str().is_some_and(&pred))
            .await;
        value.as_str().unwrap().to_string()
    }

    /// Clicks `css`, scrolled to the middle of the screen first (as an operator does; on a phone
    /// the messages cover the screen's bottom).
    async fn click(&self, css: &str) {
        self.js(&format!(
            "document.querySelector({css:?}).scrollIntoView({{block: 'center'}})"
        ))
        .await;
        let element = self.client.find(Locator::Css(css)).await.unwrap();
        element
            .click()
            .await
            .unwrap_or_else(|e| panic!("{}: click {css}: {e}", self.prefix));
    }

    async fn displayed(&self, css: &str) -> bool {
        self.client
            .find(Locator::Css(css))
            .await
            .unwrap()
            .is_displayed()
            .await
            .unwrap()
    }

    /// Ends the browser session (and with it the browser).
    async fn close(&self) {
        self.client.clone().close().await.unwrap();
    }

    async fn shot(&self, name: &str) {
        let png = self.client.screenshot().await.unwrap();
        std::fs::write(self.shots.join(format!("{}-{name}.png", self.prefix)), png).unwrap();
    }

    /// Sets a file input to a new file holding `text`.
    async fn import(&self, name: &str, text: &str, dir: &Path) {
        let file = dir.join(format!("{}-{name}", self.prefix));
        std::fs::write(&file, text).unwrap();
        self.client
            .find(Locator::Css("#import-file"))
            .await
            .unwrap()
            .send_keys(&file.display().to_string())
            .await
            .unwrap();
    }

    /// Sets `css`'s value and fires `change` (and `input`), as typing and leaving the field does.
    async fn set_value(&self, css: &str, value: &str) {
        self.js(&format!(
            "const e = document.querySelector({css:?}); e.focus(); e.value = {value:?}; e.dispatchEvent(new Event('input', {{bubbles: true}})); e.dispatchEvent(new Event('change', {{bubbles: true}}));"
        ))
        .await;
    }

    /// Where world point (x, y) mm is drawn, in CSS pixels from the arena canvas's centre (the
    /// origin of WebDriver's element offsets).
    async fn arena_offset(&self, x: f64, y: f64) -> (f64, f64) {
        let v = self
            .js(&format!(
                "const v = window.waylink.view; const s = v.toScreen({{x: {x}, y: {y}}}); return [s.x - v.width / 2, s.y - v.height / 2];"
            ))
            .await;
        (v[0].as_f64().unwrap(), v[1].as_f64().unwrap())
    }

    /// Clicks the arena at world point (x, y) mm.
    async fn click_world(&self, x: f64, y: f64) {
        self.js("document.getElementById('arena').scrollIntoView({block: 'center'})")
            .await;
        let (dx, dy) = self.arena_offset(x, y).await;
        let canvas = self.client.find(Locator::Css("#arena")).await.unwrap();
        let actions = MouseActions::new("mouse".into())
            .then(PointerAction::MoveToElement {
                element: canvas,
                duration: None,
                x: dx,
                y: dy,
            })
            .then(PointerAction::Down {
                button: MOUSE_BUTTON_LEFT,
            })
            .then(PointerAction::Up {
                button: MOUSE_BUTTON_LEFT,
            });
        self.client.perform_actions(actions).await.unwrap();
    }

    /// Presses `key` with the focus on `css`.
    async fn key_on(&self, css: &str, key: &str) {
        self.js(&format!("document.querySelector({css:?}).focus()"))
            .await;
        self.client
            .find(Locator::Css(css))
            .await
            .unwrap()
            .send_keys(key)
            .await
            .unwrap();
    }

    /// Loads the page and waits until it is live with every robot of `names` placed.
    async fn load(&self, names: &[&str]) {
        self.client
            .goto(&format!("http://{}/", self.daemon.addr))
            .await
            .unwrap();
        self.wait_text("#link-badge", 10, "link badge", |t| t == "connected")
            .await;
        self.wait_text("#ws-state", 10, "telemetry", |t| t.ends_with("live"))
            .await;
        let names = json!(names);
        self.wait_js(
            &format!("return {names}.map((n) => !!window.waylink.robot(n)?.pose)"),
            10,
            "every robot's pose",
            |v| {
                v.as_array()
                    .is_some_and(|a| a.iter().all(|p| *p == json!(true)))
            },
        )
        .await;
    }

    /// Loads the page with nothing kept from before (drafts, obstacles), as [`Page::load`].
    async fn load_fresh(&self, names: &[&str]) {
        self.load(names).await;
        self.js("localStorage.clear()").await;
        self.load(names).await;
    }

    /// Polls `script` until it gives `expected`, within `secs`.
    async fn wait_eq(&self, script: &str, secs: u64, what: &str, expected: Value) -> Value {
        self.wait_js(script, secs, what, |v| *v == expected).await
    }

    /// Opens the side panel's `<details>` that holds `css`.
    async fn open_panel(&self, css: &str) {
        self.js(&format!("document.querySelectorAll('#side details').forEach((d) => {{ if (d.querySelector({css:?})) d.open = true; }})")).await;
    }

    /// Picks robot `name` in the header's list, as an operator does.
    async fn pick(&self, name: &str) {
        self.js(&format!("const p = document.getElementById('robot-picker'); p.value = {name:?}; p.dispatchEvent(new Event('change'));")).await;
        self.wait_js("return window.waylink.picked", 5, "the pick", |v| {
            *v == json!(name)
        })
        .await;
    }

    /// The texts of the messages shown.
    async fn messages(&self) -> String {
        self.js("return window.waylink.messages.map((m) => m.text).join(' | ')")
            .await
            .as_str()
            .unwrap_or_default()
            .to_string()
    }

    async fn scene(&self, expression: &str) -> Value {
        self.js(&format!(
            "const s = window.waylink.scene; return {expression};"
        ))
        .await
    }

    /// Sets the page's viewport (the window's inner size) to `width` × `height`.
    async fn viewport(&self, width: u32, height: u32) {
        self.client.set_window_size(width, height).await.unwrap();
        let inner = self
            .js("return [window.innerWidth, window.innerHeight]")
            .await;
        let (iw, ih) = (
            inner[0].as_u64().unwrap() as u32,
            inner[1].as_u64().unwrap() as u32,
        );
        if (iw, ih) != (width, height) {
            self.client
                .set_window_size(2 * width - iw, 2 * height - ih)
                .await
                .unwrap();
        }
        let inner = self
            .js("return [window.innerWidth, window.innerHeight]")
            .await;
        assert_eq!(inner, json!([width, height]), "the viewport");
    }

    /// Runs axe-core on the page; answers the critical and serious violations.
    async fn audit(&self) -> Value {
        self.client.execute(&self.axe, vec![]).await.unwrap();
        self.client
            .execute_async(
                "const done = arguments[arguments.length - 1];
                 axe.run(document, { resultTypes: ['violations'] }).then((r) => done(r.violations
                   .filter((v) => v.impact === 'critical' || v.impact === 'serious')
                   .map((v) => ({ id: v.id, impact: v.impact, help: v.help, nodes: v.nodes.slice(0, 5).map((n) => n.target.join(' ')) }))));",
                vec![],
            )
            .await
            .unwrap()
    }
}

impl Page {
    /// Runs axe-core on the page; answers what it marks "needs review" for `rules`, as
    /// `[rule, node]` pairs.
    async fn needs_review(&self, rules: &[&str]) -> Value {
        self.client.execute(&self.axe, vec![]).await.unwrap();
        self.client
            .execute_async(
                "const [rules, done] = [arguments[0], arguments[arguments.length - 1]];
                 axe.run(document, { resultTypes: ['incomplete'], runOnly: rules }).then((r) => done(r.incomplete
                   .flatMap((v) => v.nodes.map((n) => [v.id, n.target.join(' ')]))));",
                vec![json!(rules)],
            )
            .await
            .unwrap()
    }
}

fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// Starts chromedriver and a headless Chromium; answers the driver process, the client and the
/// profile directory (kept until the test ends).
async fn start_browser() -> (Process, Client, TempDir) {
    let driver_port = free_port();
    let driver = Process(
        Command::new(CHROMEDRIVER)
            .arg(format!("--port={driver_port}"))
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    wait_until(Duration::from_secs(10), "chromedriver", || {
        std::net::TcpStream::connect(("127.0.0.1", driver_port)).ok()
    });
    let profile = TempDir::new("chrome-profile");
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({
            "binary": CHROMIUM,
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--hide-scrollbars", "--window-size=1280,800", format!("--user-data-dir={}", profile.0.display()),
            ],
            "excludeSwitches": ["enable-logging"],
        }),
    );
    let client = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{driver_port}"))
        .await
        .expect("cannot start Chromium through chromedriver");
    (driver, client, profile)
}

/// The `far` robot: an emulator process on TCP, killed and started again to cut the link.
struct FarRobot {
    port: u16,
    log: PathBuf,
    emulator: Emulator,
}

impl FarRobot {
    fn start(dir: &Path) -> Self {
        let port = free_port();
        let log = dir.join("far-robot.log");
        let emulator = Self::spawn(port, &log);
        Self {
            port,
            log,
            emulator,
        }
    }

    fn spawn(port: u16, log: &Path) -> Emulator {
        Emulator::start(
            &[
                "--tcp",
                &format!("127.0.0.1:{port}"),
                "--telemetry-hz",
                "20",
            ],
            log,
        )
    }

    fn kill(&mut self) {
        self.emulator.process.kill();
    }

    /// A new robot process on the same address: to the daemon, the robot rebooted.
    fn restart(&mut self) {
        self.emulator = Self::spawn(self.port, &self.log);
    }
}

/// A daemon with its robots, and a browser for its page: what each test starts with.
struct Launched {
    page: Page,
    _driver: Process,
    _profile: TempDir,
}

/// Starts `waylinkd` with `robots` (`NAME=ADDRESS`) in `dir`, waits until each is connected,
/// and starts the browser, its screenshots named from `prefix`; None (said loudly) if Chromium
/// or axe-core is missing.
async fn launch(dir: &Path, robots: &[String], prefix: &str) -> Option<Launched> {
    if !browser_available() {
        return None;
    }
    let axe = axe_source()?;
    let daemon = Daemon::start(dir, robots);
    for robot in robots {
        let name = robot.split('=').next().unwrap();
        daemon.wait_robot(name, Duration::from_secs(10), "connected", |s| {
            s["link"] == "connected"
        });
    }
    let (driver, client, profile) = start_browser().await;
    let shots = repo_target().join("browser-screenshots");
    std::fs::create_dir_all(&shots).unwrap();
    Some(Launched {
        page: Page {
            client,
            daemon,
            shots,
            prefix: prefix.to_string(),
            axe,
        },
        _driver: driver,
        _profile: profile,
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ground_station_page_at_phone_laptop_and_desktop_sizes() {
    let dir = TempDir::new("browser");
    let mut far = FarRobot::start(&dir.0);
    let robots = [
        "emu=emulator:speed=10,telemetry_hz=100".to_string(),
        "second=emulator:telemetry_hz=20".to_string(),
        format!("far=tcp:127.0.0.1:{}", far.port),
    ];
    let Some(mut launched) = launch(&dir.0, &robots, "").await else {
        return;
    };
    // The second robot stands elsewhere on the arena, facing up.
    let (code, _) = http(
        &launched.page.daemon.addr,
        "POST",
        "/api/robots/second/pose",
        Some("application/json"),
        br#"{"x":800,"y":1200,"theta":1.57}"#,
    )
    .unwrap();
    assert_eq!(code, 200);
    let page = &mut launched.page;
    let started = Instant::now();
    for (k, (width, height)) in VIEWPORTS.into_iter().enumerate() {
        page.prefix = format!("{width}x{height}");
        let at = Instant::now();
        one_viewport(page, &mut far, &dir.0, k, width, height).await;
        eprintln!("{}: {:.1} s", page.prefix, at.elapsed().as_secs_f64());
    }
    eprintln!(
        "browser test: {:.1} s for the three viewports",
        started.elapsed().as_secs_f64()
    );
    page.close().await;
}

/// Every item at one viewport, on a freshly loaded page.
async fn one_viewport(
    page: &Page,
    far: &mut FarRobot,
    dir: &Path,
    k: usize,
    width: u32,
    height: u32,
) {
    page.viewport(width, height).await;
    // A fresh page at each size: no drafts or obstacles kept from the last one.
    page.load_fresh(&["emu", "second", "far"]).await;
    page.shot("01-loaded").await;
    // Measured, not asserted: first paint and what the page loaded.
    let load = page
        .js("const paint = performance.getEntriesByName('first-contentful-paint')[0];
             const files = [performance.getEntriesByType('navigation')[0], ...performance.getEntriesByType('resource')];
             return { paint: paint ? paint.startTime : null, bytes: files.reduce((n, e) => n + (e.encodedBodySize || 0), 0), files: files.length };")
        .await;
    eprintln!(
        "{}: first contentful paint {} ms, {} bytes in {} files",
        page.prefix, load["paint"], load["bytes"], load["files"]
    );

    // 2. An import error, kept through status updates for 3 s (checked below, after checks
    // that edit nothing).
    page.import("bad.csv", "x,y\n100,100\n200,100\n500,abc\n", dir)
        .await;
    let error = format!(
        "{}-bad.csv: line 4: `500,abc` is not two numbers",
        page.prefix
    );
    let message = format!("return window.waylink.messages.map((m) => m.text).includes({error:?})");
    page.wait_js(&message, 5, "the import error", |v| *v == json!(true))
        .await;
    let shown_at = Instant::now();
    let renders_before = page
        .js("return window.waylink.renders.statusMessages")
        .await;

    layout(page, width, height).await;
    arena_fitted(page).await;
    robots(page).await;
    accessibility(page).await;

    let left = Duration::from_secs(MESSAGE_KEPT_S).saturating_sub(shown_at.elapsed());
    tokio::time::sleep(left).await;
    assert!(shown_at.elapsed() >= Duration::from_secs(MESSAGE_KEPT_S));
    assert!(
        page.displayed("#messages li").await,
        "{}: the import error is gone after {MESSAGE_KEPT_S} s",
        page.prefix
    );
    assert!(page.text("#messages").await.contains(&error));
    let rect = page
        .js("window.scrollTo(0, 0); const r = document.querySelector('#messages li').getBoundingClientRect(); return [r.top, r.bottom, window.innerHeight];")
        .await;
    assert!(
        num(&rect[0]) >= 0.0 && num(&rect[1]) <= num(&rect[2]),
        "{}: the message is out of sight: {rect}",
        page.prefix
    );
    let renders = page
        .js("return window.waylink.renders.statusMessages")
        .await;
    assert!(
        num(&renders) >= num(&renders_before) + 2.0,
        "status updates arrived meanwhile: {renders_before} → {renders}"
    );
    page.shot("02-message-kept").await;

    plans_and_table(page, k).await;
    start_run_and_charts(page).await;
    runs_and_replay(page).await;
    planner(page, dir).await;
    link_loss(page, far).await;

    // 12. No error in the page; each status message rendered once (and each pick).
    let errors = page.js("return window.waylink.errors").await;
    assert_eq!(errors, json!([]), "{}: errors in the page", page.prefix);
    let renders = page.js("return window.waylink.renders").await;
    assert_eq!(
        num(&renders["link"]),
        num(&renders["statusMessages"]) + num(&renders["picks"]),
        "{}: {renders}",
        page.prefix
    );
}

/// Item 1: the arena usable, nothing wider than the viewport, help reachable, charts in their row.
async fn layout(page: &Page, width: u32, height: u32) {
    let m = page
        .js("const r = (id) => document.getElementById(id).getBoundingClientRect().toJSON();
             const rights = [...document.querySelectorAll('.toolbar > *, header > *')].map((e) => e.getBoundingClientRect().right);
             return { arena: r('arena'), charts: r('charts'), cte: r('chart-cte'), v: r('chart-v'), help: r('help-button'),
                      maxRight: Math.max(...rights), scrollWidth: document.documentElement.scrollWidth,
                      scrollHeight: document.documentElement.scrollHeight };")
        .await;
    let (w, h) = (f64::from(width), f64::from(height));
    assert!(
        num(&m["maxRight"]) <= w + 0.5,
        "{}: a toolbar or header item reaches {} px",
        page.prefix,
        m["maxRight"]
    );
    assert!(
        num(&m["scrollWidth"]) <= w + 0.5,
        "{}: the page scrolls sideways: {m}",
        page.prefix
    );
    assert!(
        num(&m["arena"]["width"]) >= (w * 0.55).min(350.0),
        "{}: arena {m}",
        page.prefix
    );
    assert!(
        num(&m["arena"]["height"]) >= 280.0,
        "{}: arena {m}",
        page.prefix
    );
    assert!(
        num(&m["help"]["right"]) <= w && num(&m["help"]["top"]) >= 0.0,
        "{}: help {m}",
        page.prefix
    );
    for chart in ["cte", "v"] {
        let c = &m[chart];
        assert!(
            num(&c["height"]) >= 120.0 && num(&c["width"]) >= 150.0,
            "{}: chart {chart}: {m}",
            page.prefix
        );
        assert!(
            num(&c["bottom"]) <= num(&m["charts"]["bottom"]) + 0.5
                && num(&c["right"]) <= num(&m["charts"]["right"]) + 0.5,
            "{}: chart {chart} overflows its row: {m}",
            page.prefix
        );
    }
    if width >= 1280 {
        // Desktop: one screen, no scrolling, the charts' time axis on it.
        assert!(
            num(&m["scrollHeight"]) <= h + 0.5,
            "{}: the page scrolls: {m}",
            page.prefix
        );
        assert!(
            num(&m["charts"]["bottom"]) <= h + 0.5,
            "{}: charts below the fold: {m}",
            page.prefix
        );
        assert!(num(&m["arena"]["right"]) <= num(&m["charts"]["right"]) + 0.5);
    }
    // Help opens and closes at every size.
    page.js("document.getElementById('help-button').scrollIntoView()")
        .await;
    page.click("#help-button").await;
    page.wait_js(
        "return document.getElementById('help').open",
        5,
        "help open",
        |v| *v == json!(true),
    )
    .await;
    page.shot("03-help").await;
    page.click("#help form button").await;
    page.wait_js(
        "return document.getElementById('help').open",
        5,
        "help closed",
        |v| *v == json!(false),
    )
    .await;
    page.js("window.scrollTo(0, 0)").await;
}

/// Item 3: the arena outline fitted on first load: the whole table on the canvas, filling it.
async fn arena_fitted(page: &Page) {
    let m = page
        .js("const v = window.waylink.view; const a = window.waylink.scene.arena;
             return { a: v.toScreen({x: 0, y: 0}), b: v.toScreen({x: a.width, y: a.height}), w: v.width, h: v.height, arena: a };")
        .await;
    assert_eq!(m["arena"], json!({"width": 1000, "height": 1600}));
    let (x0, y0, x1, y1) = (
        num(&m["a"]["x"]),
        num(&m["a"]["y"]),
        num(&m["b"]["x"]),
        num(&m["b"]["y"]),
    );
    let (w, h) = (num(&m["w"]), num(&m["h"]));
    assert!(
        x0 >= 0.0 && x1 <= w && y1 >= 0.0 && y0 <= h,
        "{}: the arena is not all on the canvas: {m}",
        page.prefix
    );
    assert!(
        (x1 - x0) / w > 0.5 || (y0 - y1) / h > 0.8,
        "{}: the arena is not fitted: {m}",
        page.prefix
    );
}

/// Item 10: every robot drawn at once; one picked by name, and the panels follow.
async fn robots(page: &Page) {
    let drawn = page
        .scene("s.robots.map((r) => [r.name, r.picked, !!r.pose])")
        .await;
    assert_eq!(
        drawn,
        json!([
            ["emu", true, true],
            ["far", false, true],
            ["second", false, true]
        ]),
        "{}",
        page.prefix
    );
    let pose = page
        .scene("s.robots.find((r) => r.name === 'second').pose")
        .await;
    assert!(
        (num(&pose["x"]) - 800.0).abs() < 1.0 && (num(&pose["y"]) - 1200.0).abs() < 1.0,
        "{pose}"
    );
    page.pick("second").await;
    assert_eq!(page.text("#start").await, "Start second");
    page.wait_text(
        "#link-panel [data-field=address]",
        5,
        "second's link panel",
        |t| t == "emulator:speed=1",
    )
    .await;
    // 9. An empty arena says what to do.
    page.wait_js(
        "return !document.getElementById('arena-hint').hidden",
        5,
        "the hint",
        |v| *v == json!(true),
    )
    .await;
    page.shot("04-second-picked").await;
    page.pick("emu").await;
    page.wait_text(
        "#link-panel [data-field=address]",
        5,
        "emu's link panel",
        |t| t.starts_with("emulator:speed=10"),
    )
    .await;
}

/// Item 11: the audit, names, pressed states, focusable canvas, the Import focus ring.
async fn accessibility(page: &Page) {
    let violations = page.audit().await;
    assert_eq!(violations, json!([]), "{}: axe-core", page.prefix);
    // The audit does see a violation: an input without a name, planted and removed.
    page.js(
        "const i = document.createElement('input'); i.id = 'axe-probe'; document.body.append(i);",
    )
    .await;
    let planted = page.audit().await;
    page.js("document.getElementById('axe-probe').remove()")
        .await;
    assert!(
        planted
            .as_array()
            .is_some_and(|v| v.iter().any(|v| v["id"] == "label")),
        "{planted}"
    );
    let m = page
        .js("const name = (id) => document.getElementById(id).getAttribute('aria-label') || document.getElementById(id).textContent;
             document.getElementById('import-file').focus();
             const ring = getComputedStyle(document.querySelector('.file-button')).outlineStyle;
             document.getElementById('tool-draw').click();
             const pressed = ['tool-edit', 'tool-draw'].map((id) => document.getElementById(id).getAttribute('aria-pressed'));
             document.getElementById('tool-edit').click();
             return { help: name('help-button'), height: name('arena-height'), progress: name('upload-progress'),
                      csv: name('export-csv'), json: name('export-json'), ring, pressed,
                      canvas: document.getElementById('arena').tabIndex, scrubber: name('replay-scrubber') };")
        .await;
    assert_eq!(
        m,
        json!({ "help": "Help: keyboard shortcuts", "height": "arena height, mm", "progress": "upload progress",
                "csv": "Export CSV", "json": "Export JSON", "ring": "solid", "pressed": ["false", "true"],
                "canvas": 0, "scrubber": "replay time" }),
        "{}",
        page.prefix
    );
}

/// Items 4 and 9: the waypoint table edits the path drawn on the canvas; the edit is marked against
/// the robot's mission; an upload keeps the view; nudging.
async fn plans_and_table(page: &Page, k: usize) {
    page.click("#example-rectangle").await;
    page.wait_js(
        "return window.waylink.messages.length",
        5,
        "the import error cleared by the edit",
        |v| *v == json!(0),
    )
    .await;
    page.js("document.querySelectorAll('#side details').forEach((d) => { if (d.querySelector('#waypoint-table')) d.open = true; })").await;
    page.wait_js(
        "return document.querySelectorAll('#waypoint-table tbody tr').length",
        5,
        "five rows",
        |v| *v == json!(5),
    )
    .await;
    // A waypoint edited in the table moves on the canvas (drawn in the edit's colour there).
    let x = 600.0 - 10.0 * k as f64;
    page.set_value(
        "#waypoint-table tbody tr:nth-child(2) input[aria-label^='waypoint 1 x']",
        &x.to_string(),
    )
    .await;
    page.wait_js(
        "return window.waylink.scene.draft[1].x",
        5,
        "the edited waypoint",
        |v| num(v) == x,
    )
    .await;
    let state = page.text("#path-state").await;
    assert!(
        state == "modified, not uploaded" || state == "new, not uploaded",
        "{}: {state}",
        page.prefix
    );
    let colour = page
        .wait_js(
            &format!("const v = window.waylink.view; const s = v.toScreen({{x: {x}, y: 200}}); const r = v.ratio;
                      return [...v.ctx.getImageData(Math.round(s.x * r), Math.round(s.y * r), 1, 1).data];"),
            5,
            "the waypoint drawn where the table put it",
            |c| num(&c[0]) > 150.0 && num(&c[1]) < 110.0 && num(&c[2]) < 60.0,
        )
        .await;
    assert_eq!(num(&colour[3]), 255.0, "{colour}");
    // Insert after 1, delete it again, move 3 up and back.
    page.click("#waypoint-table button[aria-label$=' insert a waypoint after 1']")
        .await;
    page.wait_js(
        "return window.waylink.scene.draft.length",
        5,
        "inserted",
        |v| *v == json!(6),
    )
    .await;
    let inserted = page.scene("s.draft[2]").await;
    assert!(
        num(&inserted["x"]) == (x + 600.0) / 2.0 && num(&inserted["y"]) == 350.0,
        "{}: halfway: {inserted}",
        page.prefix
    );
    page.click("#waypoint-table button[aria-label$=' delete waypoint 2']")
        .await;
    page.wait_js(
        "return window.waylink.scene.draft.length",
        5,
        "deleted",
        |v| *v == json!(5),
    )
    .await;
    let before = page.scene("s.draft").await;
    page.click("#waypoint-table button[aria-label$=' move waypoint 3 up']")
        .await;
    page.wait_js(
        "return window.waylink.scene.draft[2]",
        5,
        "reordered",
        |v| *v == before[3],
    )
    .await;
    page.click("#waypoint-table button[aria-label$=' move waypoint 2 down']")
        .await;
    page.wait_js(
        "return window.waylink.scene.draft",
        5,
        "back in order",
        |v| *v == before,
    )
    .await;
    let summary = page.text("#path-summary").await;
    assert!(
        summary.starts_with("5 waypoints · ")
            && summary.contains(" mm · about ")
            && summary.ends_with("s at v_r 40 mm/s"),
        "{summary}"
    );
    page.shot("05-table-edit").await;

    // Upload: the edit becomes the robot's mission, and the view does not move.
    let view = "const v = window.waylink.view; return [v.scale, v.originX, v.originY];";
    let before = page.js(view).await;
    page.click("#upload").await;
    page.wait_text("#path-state", 10, "uploaded", |t| {
        t == "the robot's mission"
    })
    .await;
    page.wait_text("#mission-state", 10, "ready", |t| t == "ready")
        .await;
    assert_eq!(
        page.js(view).await,
        before,
        "{}: the view moved on upload",
        page.prefix
    );
    let mission = page.daemon.robot("emu");
    assert_eq!(mission["mission"]["count"], json!(5), "{mission}");

    // Nudging the selected waypoint: select it on the canvas, then the arrow key.
    page.click_world(x, 200.0).await;
    page.wait_js(
        "return window.waylink.scene.selected",
        5,
        "waypoint 1 selected",
        |v| *v == json!(1),
    )
    .await;
    page.key_on("#arena", &Key::Right).await;
    page.wait_js("return window.waylink.scene.draft[1].x", 5, "nudged", |v| {
        num(v) == x + 1.0
    })
    .await;
    page.wait_text("#path-state", 5, "modified", |t| {
        t == "modified, not uploaded"
    })
    .await;
    assert_eq!(page.scene("s.draftState").await, json!("modified"));
    page.shot("06-modified").await;
    page.click("#undo").await;
    page.wait_text("#path-state", 5, "as uploaded again", |t| {
        t == "the robot's mission"
    })
    .await;
}

/// Items 5, 6 and 9: away from the start, the distance and "Start from the robot"; the progress
/// while paused (keys as buttons); charts over the run's own time.
async fn start_run_and_charts(page: &Page) {
    let (code, _) = http(
        &page.daemon.addr,
        "POST",
        "/api/robots/emu/pose",
        Some("application/json"),
        br#"{"x":420,"y":520,"theta":0}"#,
    )
    .unwrap();
    assert_eq!(code, 200);
    let distance = page
        .wait_text("#start-distance-text", 5, "the start distance", |t| {
            t.starts_with("The robot is ")
        })
        .await;
    assert!(
        distance.starts_with("The robot is 388 mm from waypoint 0; a start allows d_T (27 mm)"),
        "{distance}"
    );
    assert!(page.displayed("#start-from-robot").await);
    // A start from there is refused by the daemon, and said so.
    page.click("#start").await;
    page.wait_js(
        "return window.waylink.messages.map((m) => m.text).join(' ')",
        5,
        "the refusal",
        |v| {
            v.as_str()
                .is_some_and(|t| t.contains("from the mission's first waypoint"))
        },
    )
    .await;
    page.shot("07-start-distance").await;
    page.click("#start-from-robot").await;
    page.wait_text("#mission-state", 15, "running", |t| t == "running")
        .await;
    // P pauses as the Pause button does; the progress shows.
    page.key_on("#arena", "p").await;
    page.wait_text("#mission-state", 10, "paused", |t| t == "paused")
        .await;
    page.wait_js(
        "return window.waylink.messages.length",
        5,
        "the refusal cleared by the next command",
        |v| *v == json!(0),
    )
    .await;
    let progress = page
        .wait_text("#mission-progress", 10, "progress while paused", |t| {
            t.starts_with("waypoint ")
        })
        .await;
    // In the operator's numbering: the start the daemon added is "start", their 4 follow 0.
    assert!(progress.ends_with(" of 4"), "{}: {progress}", page.prefix);
    page.shot("08-paused").await;
    page.key_on("#arena", "r").await;
    page.wait_text("#mission-state", 30, "completed", |t| t == "completed")
        .await;
    let status = page.daemon.robot("emu");
    let runs = page.daemon.get("/api/robots/emu/runs").unwrap().1;
    let report = runs.as_array().unwrap().last().unwrap().clone();
    assert_eq!(report["outcome"], "completed", "{status}");

    // 6. Charts: run-relative time from 0 to the run's length; raw velocity off by default.
    let charts = page
        .wait_js(
            "return window.waylink.charts()",
            5,
            "the run's chart",
            |c| num(&c["samples"]) > 50.0,
        )
        .await;
    let duration = num(&report["duration_s"]);
    assert!(
        num(&charts["vWindow"][0]) == 0.0 && (num(&charts["tEnd"]) - duration).abs() < 1.0,
        "{charts} against {duration} s"
    );
    assert_eq!(charts["vSeries"][0]["visible"], json!(false), "{charts}");
    // The mean has at most a point per 100 ms window of robot time (at 10 times real time and
    // 100 Hz, samples are 100 ms apart: about one each).
    assert!(
        num(&charts["vSeries"][1]["points"]) <= num(&charts["vSeries"][2]["points"]),
        "{charts}"
    );
    page.click("#legend-v input[data-series=raw]").await;
    page.wait_js(
        "return window.waylink.charts().vSeries[0].visible",
        5,
        "raw shown",
        |v| *v == json!(true),
    )
    .await;
    // Hover values.
    page.js("document.getElementById('chart-v').scrollIntoView({block: 'center'})")
        .await;
    let canvas = page.client.find(Locator::Css("#chart-v")).await.unwrap();
    let hover = MouseActions::new("mouse".into()).then(PointerAction::MoveToElement {
        element: canvas,
        duration: None,
        x: 10.0,
        y: 0.0,
    });
    page.client.perform_actions(hover).await.unwrap();
    let readout = page
        .wait_text("#chart-v-readout", 5, "hover values", |t| {
            t.contains("commanded v")
        })
        .await;
    assert!(
        readout.starts_with("t ") && readout.contains("measured v (100 ms mean)"),
        "{readout}"
    );
    // Zoom in with the key, back with 0.
    page.key_on("#chart-v", "+").await;
    let zoomed = page
        .wait_js("return window.waylink.charts().vWindow", 5, "zoomed", |w| {
            num(&w[1]) - num(&w[0]) < duration * 0.9
        })
        .await;
    assert!(num(&zoomed[0]) >= 0.0);
    page.shot("09-charts").await;
    page.key_on("#chart-v", "0").await;
    page.wait_js(
        "return window.waylink.charts().vWindow[0]",
        5,
        "all again",
        |v| num(v) == 0.0,
    )
    .await;
}

/// Item 7: a run shown over the dimmed trail with its charts and both metrics; replayed with the
/// scrubber; cleared.
async fn runs_and_replay(page: &Page) {
    page.wait_js(
        "return document.querySelectorAll('#runs-table button[data-run]').length",
        10,
        "a run row",
        |v| num(v) >= 1.0,
    )
    .await;
    page.js(
        "document.querySelector('#runs-table button[data-run]').scrollIntoView({block: 'center'})",
    )
    .await;
    page.click("#runs-table button[data-run]").await;
    page.wait_js(
        "return !!window.waylink.scene.run",
        10,
        "the run shown",
        |v| *v == json!(true),
    )
    .await;
    assert_eq!(
        page.js("return window.waylink.charts().run").await,
        json!(true)
    );
    let source = page.text("#run-source").await;
    assert!(
        source.starts_with("replayed from its recording"),
        "{source}"
    );
    let metrics = page.js("return [...document.querySelectorAll('#run-metrics tbody tr')].map((tr) => [...tr.children].map((c) => c.textContent))").await;
    let avg = &metrics[0];
    assert_eq!(avg[0], "avg cross-track error, mm");
    assert!(
        num(&Value::from(
            avg[1].as_str().unwrap().parse::<f64>().unwrap_or(f64::NAN)
        )) > 0.0,
        "robot's own: {metrics}"
    );
    assert!(
        avg[2]
            .as_str()
            .unwrap()
            .parse::<f64>()
            .is_ok_and(|v| v > 0.0),
        "ground-scored: {metrics}"
    );
    // The scrubber: halfway, then the end.
    page.set_value("#replay-scrubber", "500").await;
    let half = page
        .wait_js(
            "return window.waylink.scene.run.replay",
            5,
            "replay halfway",
            |r| r.is_object(),
        )
        .await;
    let length = page
        .js("return document.getElementById('replay-time').textContent")
        .await;
    let t = num(&half["t"]);
    assert!(t > 0.0, "{half} of {length}");
    let track = page.scene("s.run.track").await;
    let near_track = track.as_array().unwrap().iter().any(|p| {
        (num(&p["x"]) - num(&half["pose"]["x"])).hypot(num(&p["y"]) - num(&half["pose"]["y"]))
            < 15.0
    });
    assert!(near_track, "the replayed pose {half} lies on the track");
    page.shot("10-replay").await;
    // The audit again, with the run's view, the waypoint table and the charts' legends shown.
    let violations = page.audit().await;
    assert_eq!(
        violations,
        json!([]),
        "{}: axe-core, a run shown",
        page.prefix
    );
    page.set_value("#replay-scrubber", "1000").await;
    let end = page
        .wait_js(
            "return window.waylink.scene.run.replay.pose",
            5,
            "replay at the end",
            |p| (num(&p["x"]) - 200.0).hypot(num(&p["y"]) - 200.0) < 40.0,
        )
        .await;
    assert!(end.is_object());
    page.click("#replay-play").await;
    page.wait_js(
        "return window.waylink.scene.run.replay.t",
        5,
        "playing from the start",
        |v| num(v) > 0.2,
    )
    .await;
    page.click("#run-clear").await;
    page.wait_js(
        "return [!!window.waylink.scene.run, window.waylink.charts().run]",
        5,
        "the run cleared",
        |v| *v == json!([false, false]),
    )
    .await;
}

/// Items 3, 5 and 2: the paper's obstacles, numbered; one selected on the canvas and deleted; a
/// planner refusal kept; a plan from the robot.
async fn planner(page: &Page, dir: &Path) {
    page.click("#example-plan").await;
    page.wait_text("#plan-result", 10, "planned", |t| t.contains("waypoints,"))
        .await;
    page.js("document.querySelectorAll('#side details').forEach((d) => { if (d.querySelector('#obstacle-list')) d.open = true; })").await;
    let list = page.js("return [...document.querySelectorAll('#obstacle-list li')].map((li) => li.firstChild.textContent)").await;
    assert_eq!(list[0], "#0: circle (330, 520) r 110", "{list}");
    assert_eq!(list.as_array().unwrap().len(), 4);
    assert_eq!(page.scene("s.clearance").await, json!(42));
    page.shot("11-obstacles").await;
    page.click_world(330.0, 560.0).await;
    page.wait_js(
        "return window.waylink.scene.selectedObstacle",
        5,
        "obstacle 0 selected",
        |v| *v == json!(0),
    )
    .await;
    page.key_on("#arena", &Key::Delete).await;
    page.wait_js(
        "return window.waylink.scene.obstacles.length",
        5,
        "obstacle 0 deleted",
        |v| *v == json!(3),
    )
    .await;
    let first = page
        .js("return document.querySelector('#obstacle-list li button').textContent")
        .await;
    assert!(first.as_str().unwrap().starts_with("#0: rect"), "{first}");
    // A goal inside an obstacle: refused, and the refusal stays through status updates.
    page.import("goal-inside.csv", "x,y\n200,200\n700,810\n", dir)
        .await;
    page.wait_text("#path-summary", 5, "imported", |t| {
        t.starts_with("2 waypoints")
    })
    .await;
    page.click("#plan").await;
    let refused = "return window.waylink.messages.map((m) => m.text).filter((t) => t.startsWith('plan refused')).length";
    page.wait_js(refused, 10, "the refusal", |v| *v == json!(1))
        .await;
    let seen = num(&page
        .js("return window.waylink.renders.statusMessages")
        .await);
    page.wait_js(
        "return window.waylink.renders.statusMessages",
        5,
        "two status updates",
        |v| num(v) >= seen + 2.0,
    )
    .await;
    assert_eq!(
        page.js(refused).await,
        json!(1),
        "{}: the planner refusal is gone",
        page.prefix
    );
    // From the robot (left ticked by "Plan example"): one waypoint, the goal, is enough.
    page.import("goal.csv", "x,y\n700,1400\n", dir).await;
    assert_eq!(
        page.js("return document.getElementById('plan-from-robot').checked")
            .await,
        json!(true)
    );
    page.click("#plan").await;
    let result = page
        .wait_text("#plan-result", 10, "planned from the robot", |t| {
            t.ends_with("from the robot")
        })
        .await;
    let start = page.scene("s.draft[0]").await;
    let pose = page.daemon.robot("emu")["pose"].clone();
    assert!(
        (num(&start["x"]) - num(&pose["x"])).hypot(num(&start["y"]) - num(&pose["y"])) < 1.0,
        "{result}: starts at {start}, robot at {pose}"
    );
    page.shot("12-planned-from-robot").await;
}

/// Item 8: the far robot runs, its link goes: the last known state with its age, keys as buttons,
/// errors cleared on reconnect, its trail broken across the reboot.
async fn link_loss(page: &Page, far: &mut FarRobot) {
    page.pick("far").await;
    page.wait_text(
        "#link-panel [data-field=address]",
        5,
        "far's link panel",
        |t| t.starts_with("tcp:"),
    )
    .await;
    let pose = page.daemon.robot("far")["pose"].clone();
    let goal = json!({ "waypoints": [{ "x": num(&pose["x"]) + 300.0, "y": num(&pose["y"]) }, { "x": num(&pose["x"]) + 600.0, "y": num(&pose["y"]) }] });
    let (code, answer) = page
        .daemon
        .put_json("/api/robots/far/mission?from=robot", &goal);
    assert_eq!(code, 202, "{answer}");
    page.wait_text("#mission-state", 10, "far ready", |t| t == "ready")
        .await;
    page.click("#start").await;
    page.wait_text("#mission-state", 10, "far running", |t| t == "running")
        .await;
    wait_trail(page, "far", 1.0, "far's trail").await;
    far.kill();
    let text = page
        .wait_text("#mission-state", 10, "the last known state", |t| {
            t.starts_with("last known: running, ")
        })
        .await;
    assert!(text.ends_with(" s ago"), "{text}");
    assert!(page.displayed("#lost-banner").await);
    // The state's age goes on (checked after a second, while nothing else changes).
    let aged = page
        .wait_text("#mission-state", 5, "the age growing", |t| t != text)
        .await;
    assert!(aged.starts_with("last known: running, "), "{aged}");
    // Stop stays enabled, and X does what the button does: it is sent, and the page says it was
    // not delivered.
    assert_eq!(
        page.js("return document.getElementById('stop').disabled")
            .await,
        json!(false)
    );
    page.key_on("#arena", "x").await;
    page.wait_js(
        "return window.waylink.messages.map((m) => m.text).join(' ')",
        5,
        "the stop not delivered",
        |v| {
            v.as_str()
                .is_some_and(|t| t.starts_with("Stop far was NOT delivered: "))
        },
    )
    .await;
    // A refusal during the outage (setting the pose: 503), cleared when the link comes back.
    page.js("document.querySelectorAll('#side details').forEach((d) => { if (d.querySelector('#set-pose')) d.open = true; })").await;
    page.click("#set-pose").await;
    page.wait_js("return window.waylink.messages.length", 5, "the 503", |v| {
        *v == json!(1)
    })
    .await;
    page.shot("13-link-lost").await;
    far.restart();
    page.wait_text("#link-badge", 15, "far back", |t| t == "connected")
        .await;
    page.wait_js(
        "return window.waylink.messages.length",
        5,
        "old errors cleared on reconnect",
        |v| *v == json!(0),
    )
    .await;
    // The rebooted robot runs nothing: the run was interrupted.
    page.wait_text("#mission-state", 10, "the state after the reboot", |t| {
        t != "running" && !t.starts_with("last known")
    })
    .await;
    let trail = page
        .wait_js(
            "return window.waylink.robot('far')",
            10,
            "a new trail segment after the reboot",
            |r| num(&r["trailSegments"]) >= 2.0,
        )
        .await;
    assert!(num(&trail["trailPoints"]) >= 3.0, "{trail}");
    page.shot("14-link-back").await;
}

// The operator's trust (issue 25): one test per item, each on its own daemon and page.

/// Two emulated robots standing at one spot, (200, 200): `emu` (10 times real time) and `twin`.
fn two_robots_at_one_spot() -> [String; 2] {
    [
        "emu=emulator:speed=10,telemetry_hz=50".to_string(),
        "twin=emulator:telemetry_hz=20".to_string(),
    ]
}

/// A page at `width` × `height` on a daemon with [`two_robots_at_one_spot`], loaded; its
/// screenshots and data directory named from `name`. None if the browser is missing.
async fn two_robots_page(name: &str, width: u32, height: u32) -> Option<(TempDir, Launched)> {
    let dir = TempDir::new(&format!("browser-{name}"));
    let launched = launch(&dir.0, &two_robots_at_one_spot(), name).await?;
    launched.page.viewport(width, height).await;
    launched.page.load(&["emu", "twin"]).await;
    Some((dir, launched))
}

/// The length of the picked robot's draft.
async fn draft_len(page: &Page) -> Value {
    page.scene("s.draft.length").await
}

/// A click on the arena at a robot's position adds a waypoint and keeps the picked robot (the
/// old page picked the robot clicked); every command button names the robot it goes to.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_click_on_a_robot_adds_a_waypoint_and_keeps_the_picked_robot() {
    let Some((_dir, launched)) = two_robots_page("pick", 1280, 800).await else {
        return;
    };
    let page = &launched.page;
    let both = page
        .scene("s.robots.map((r) => [r.name, Math.round(r.pose.x), Math.round(r.pose.y)])")
        .await;
    assert_eq!(both, json!([["emu", 200, 200], ["twin", 200, 200]]));
    assert_eq!(page.js("return window.waylink.picked").await, json!("emu"));
    // Nothing axe marks "needs review" for contrast or names on the readouts, the hint, Help.
    let review = page
        .needs_review(&["color-contrast", "label-content-name-mismatch"])
        .await;
    let named: Vec<&Value> = review
        .as_array()
        .unwrap()
        .iter()
        .filter(|v| {
            let node = v[1].as_str().unwrap_or_default();
            v[0] == "label-content-name-mismatch"
                || ["readout", "arena-hint", "help-button"]
                    .iter()
                    .any(|id| node.contains(id))
        })
        .collect();
    assert!(named.is_empty(), "axe needs review: {named:?}");
    // Two robots at one spot: one label naming both, the picked one first.
    page.wait_eq(
        "return window.waylink.drawn.labels",
        5,
        "one label for both",
        json!(["emu + twin"]),
    )
    .await;
    let buttons = "return ['upload', 'start', 'pause', 'resume', 'stop'].map((id) => document.getElementById(id).textContent)";
    assert_eq!(
        page.js(buttons).await,
        json!([
            "Upload to emu",
            "Start emu",
            "Pause emu",
            "Resume emu",
            "Stop emu"
        ])
    );
    // A click on both robots adds a waypoint there and keeps emu picked; the same for twin.
    for name in ["emu", "twin"] {
        page.pick(name).await;
        page.click_world(200.0, 200.0).await;
        page.wait_eq(
            "return window.waylink.scene.draft.length",
            5,
            "a waypoint",
            json!(1),
        )
        .await;
        // On the robots: well inside their 37 mm radius (a pixel is about 3 mm here).
        let first = page.scene("s.draft[0]").await;
        assert!(
            (num(&first["x"]) - 200.0).hypot(num(&first["y"]) - 200.0) < 15.0,
            "{first}"
        );
        assert_eq!(
            page.js(
                "return [window.waylink.picked, document.getElementById('robot-picker').value]"
            )
            .await,
            json!([name, name])
        );
        page.shot(&format!("click-on-robots-{name}")).await;
    }
    assert_eq!(
        page.js(buttons).await,
        json!([
            "Upload to twin",
            "Start twin",
            "Pause twin",
            "Resume twin",
            "Stop twin"
        ])
    );
    page.close().await;
}

/// Each robot keeps its own draft, with its undo, through a switch of robots and a reload; the
/// planner's obstacles survive a reload; removed obstacles come back with Undo. (The old page
/// threw the draft away on a switch, and lost every obstacle on a reload.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn drafts_are_kept_per_robot_through_a_switch_and_a_reload() {
    let Some((_dir, launched)) = two_robots_page("drafts", 1280, 800).await else {
        return;
    };
    let page = &launched.page;
    page.click_world(300.0, 300.0).await;
    page.click_world(500.0, 300.0).await;
    page.wait_eq(
        "return window.waylink.scene.draft.length",
        5,
        "emu's draft",
        json!(2),
    )
    .await;
    let emu_draft = page.scene("s.draft").await;
    page.pick("twin").await;
    assert_eq!(
        draft_len(page).await,
        json!(0),
        "twin has a draft of its own"
    );
    page.click_world(400.0, 600.0).await;
    page.wait_eq(
        "return window.waylink.scene.draft.length",
        5,
        "twin's draft",
        json!(1),
    )
    .await;
    page.pick("emu").await;
    page.wait_eq(
        "return window.waylink.scene.draft",
        5,
        "emu's draft back",
        emu_draft,
    )
    .await;
    assert_eq!(
        page.js("return document.getElementById('undo').disabled")
            .await,
        json!(false),
        "emu's undo history is kept"
    );
    assert_eq!(page.text("#path-state").await, "new, not uploaded");
    // The paper's obstacles, then a reload: drafts and obstacles are still there.
    page.click("#example-plan").await;
    page.wait_text("#plan-result", 10, "planned", |t| t.contains("waypoints,"))
        .await;
    let planned = page.scene("s.draft").await;
    page.load(&["emu", "twin"]).await;
    page.wait_eq(
        "return window.waylink.scene.draft",
        5,
        "emu's draft after a reload",
        planned,
    )
    .await;
    assert_eq!(page.scene("s.obstacles.length").await, json!(4));
    page.pick("twin").await;
    page.wait_eq(
        "return window.waylink.scene.draft.length",
        5,
        "twin's draft after a reload",
        json!(1),
    )
    .await;
    // Clearing the obstacles offers Undo, which brings them back.
    page.click("#clear-obstacles").await;
    page.wait_eq(
        "return window.waylink.scene.obstacles.length",
        5,
        "cleared",
        json!(0),
    )
    .await;
    assert!(page.messages().await.contains("removed 4 obstacles"));
    page.shot("undo-offered").await;
    page.click("#messages button.action").await;
    page.wait_eq(
        "return window.waylink.scene.obstacles.length",
        5,
        "undone",
        json!(4),
    )
    .await;
    page.close().await;
}

/// "Plan example" leaves "from the robot" as it was, and a Plan it cannot make says why and
/// clears the old result. (The old page unticked it, and the next Plan said only "place at
/// least two".)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn plan_example_keeps_from_the_robot_and_a_refusal_says_why() {
    let Some((_dir, launched)) = two_robots_page("plan", 1280, 800).await else {
        return;
    };
    let page = &launched.page;
    page.click("#example-plan").await;
    page.wait_text("#plan-result", 10, "planned", |t| t.contains("waypoints,"))
        .await;
    assert_eq!(
        page.js("return document.getElementById('plan-from-robot').checked")
            .await,
        json!(true)
    );
    // From the first waypoint, with one waypoint: refused, saying why.
    page.click("#plan-from-robot").await;
    page.click("#clear-path").await;
    page.click_world(600.0, 1300.0).await;
    page.click("#plan").await;
    let said = page
        .wait_js(
            "return window.waylink.messages.map((m) => m.text).join(' ')",
            5,
            "the refusal",
            |v| v.as_str().is_some_and(|t| t.contains("place at least two")),
        )
        .await;
    assert!(
        said.as_str().unwrap().contains("\"from the robot\" is off"),
        "{said}"
    );
    assert_eq!(page.text("#plan-result").await, "");
    page.close().await;
}

/// Dispatches touch pointer events on the arena: `steps` of `[type, finger, x, y]`, x and y in
/// CSS pixels from the canvas's top left corner.
async fn touch(page: &Page, steps: Value) {
    page.js(&format!(
        "const c = document.getElementById('arena'); const r = c.getBoundingClientRect();
         for (const [type, id, x, y] of {steps}) c.dispatchEvent(new PointerEvent(type, {{
           pointerId: 10 + id, pointerType: 'touch', isPrimary: id === 0, clientX: r.left + x, clientY: r.top + y,
           bubbles: true, cancelable: true, buttons: type === 'pointerup' ? 0 : 1 }}));"
    ))
    .await;
}

/// On a phone: a pinch zooms and adds nothing, two fingers pan, one finger's swipe adds nothing
/// (the page scrolls: the arena lets the browser pan, unless a drawing tool is on), a tap adds a
/// waypoint; every target is at least 44 px. (On the old page a pinch added waypoints and the
/// arena never let the page scroll.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn touch_pinch_zooms_two_fingers_pan_and_one_finger_scrolls() {
    let Some((_dir, launched)) = two_robots_page("touch", 390, 844).await else {
        return;
    };
    let page = &launched.page;
    page.js("document.getElementById('arena').scrollIntoView({block: 'center'})")
        .await;
    let view = "const v = window.waylink.view; return [v.scale, v.originX, v.originY];";
    let before = page.js(view).await;
    touch(
        page,
        json!([
            ["pointerdown", 0, 150, 150],
            ["pointerdown", 1, 200, 150],
            ["pointermove", 1, 250, 150],
            ["pointermove", 0, 100, 150],
            ["pointerup", 0, 100, 150],
            ["pointerup", 1, 250, 150]
        ]),
    )
    .await;
    let zoomed = page.js(view).await;
    assert!(
        (num(&zoomed[0]) / num(&before[0]) - 3.0).abs() < 0.01,
        "a pinch from 50 to 150 px zooms 3 times: {before} → {zoomed}"
    );
    assert_eq!(draft_len(page).await, json!(0), "the pinch added waypoints");
    touch(
        page,
        json!([
            ["pointerdown", 0, 100, 100],
            ["pointerdown", 1, 150, 100],
            ["pointermove", 0, 100, 140],
            ["pointermove", 1, 150, 140],
            ["pointerup", 0, 100, 140],
            ["pointerup", 1, 150, 140]
        ]),
    )
    .await;
    let panned = page.js(view).await;
    assert!(
        (num(&panned[0]) / num(&zoomed[0]) - 1.0).abs() < 1e-9
            && (num(&panned[2]) - num(&zoomed[2]) - 40.0).abs() < 0.01,
        "two fingers 40 px down pan 40 px: {zoomed} → {panned}"
    );
    assert_eq!(draft_len(page).await, json!(0));
    // One finger: a swipe adds nothing, and the browser may scroll the page; a tap adds.
    touch(
        page,
        json!([
            ["pointerdown", 0, 100, 100],
            ["pointermove", 0, 100, 130],
            ["pointermove", 0, 100, 160],
            ["pointerup", 0, 100, 160]
        ]),
    )
    .await;
    assert_eq!(
        draft_len(page).await,
        json!(0),
        "the swipe added a waypoint"
    );
    let action = "return getComputedStyle(document.getElementById('arena')).touchAction";
    assert_eq!(page.js(action).await, json!("pan-x pan-y"));
    touch(
        page,
        json!([["pointerdown", 0, 120, 120], ["pointerup", 0, 121, 121]]),
    )
    .await;
    page.wait_eq(
        "return window.waylink.scene.draft.length",
        5,
        "a tap's waypoint",
        json!(1),
    )
    .await;
    page.click("#tool-draw").await;
    assert_eq!(
        page.js(action).await,
        json!("none"),
        "drawing takes one finger"
    );
    page.click("#tool-edit").await;
    // Every target of the page at least 44 px (those laid out: closed panels hide theirs).
    page.js("document.querySelectorAll('#side details').forEach((d) => { d.open = true; })")
        .await;
    let small = page
        .js("return [...document.querySelectorAll('button, select, input, summary, .file-button, label:has(> input[type=checkbox])')]
               .filter((e) => e.getClientRects().length && !e.closest('.visually-hidden, dialog') && !e.classList.contains('visually-hidden') && e.type !== 'checkbox')
               .map((e) => [e.id || e.textContent.trim().slice(0, 20) || e.getAttribute('aria-label'), e.getBoundingClientRect()])
               .filter(([, r]) => r.height < 44 || r.width < 44).map(([n, r]) => `${n}: ${r.width.toFixed(0)}×${r.height.toFixed(0)}`)")
        .await;
    assert_eq!(small, json!([]), "targets under 44 px");
    page.shot("targets").await;
    page.close().await;
}

/// During a link outage Stop stays enabled and, sent, the page says it was not delivered; the
/// banner stays in sight on a phone scrolled to the bottom; after the robot's reboot the page
/// no longer calls the old path the robot's mission and says to upload it again. (On the old
/// page Stop was disabled, the banner scrolled away, and the old path stayed "the robot's
/// mission".)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn stop_stays_reachable_in_an_outage_and_the_mission_follows_a_reboot() {
    let dir = TempDir::new("browser-outage");
    let mut far = FarRobot::start(&dir.0);
    let robots = [
        "emu=emulator:telemetry_hz=20".to_string(),
        format!("far=tcp:127.0.0.1:{}", far.port),
    ];
    let Some(launched) = launch(&dir.0, &robots, "outage").await else {
        return;
    };
    let page = &launched.page;
    page.viewport(390, 844).await;
    page.load(&["emu", "far"]).await;
    page.pick("far").await;
    let pose = page.daemon.robot("far")["pose"].clone();
    let goal = json!({ "waypoints": [{ "x": num(&pose["x"]) + 300.0, "y": num(&pose["y"]) }, { "x": num(&pose["x"]) + 600.0, "y": num(&pose["y"]) }] });
    let (code, answer) = page
        .daemon
        .put_json("/api/robots/far/mission?from=robot", &goal);
    assert_eq!(code, 202, "{answer}");
    page.wait_text("#mission-state", 10, "far ready", |t| t == "ready")
        .await;
    page.wait_text("#path-state", 10, "the mission shown", |t| {
        t == "the robot's mission"
    })
    .await;
    page.click("#start").await;
    page.wait_text("#mission-state", 10, "far running", |t| t == "running")
        .await;
    far.kill();
    page.wait_text("#link-badge", 10, "the outage", |t| t != "connected")
        .await;
    assert_eq!(
        page.js("return document.getElementById('stop').disabled")
            .await,
        json!(false),
        "Stop is disabled during the outage"
    );
    let banner = page
        .js("window.scrollTo(0, document.documentElement.scrollHeight); const r = document.getElementById('lost-banner').getBoundingClientRect();
             return [window.scrollY, r.top, r.bottom, window.innerHeight];")
        .await;
    assert!(
        num(&banner[0]) > 0.0 && num(&banner[1]) >= 0.0 && num(&banner[2]) <= num(&banner[3]),
        "the banner is out of sight at the page's bottom: {banner}"
    );
    page.click("#stop").await;
    let said = page
        .wait_js(
            "return window.waylink.messages.map((m) => m.text).join(' ')",
            10,
            "the stop's fate",
            |v| {
                v.as_str()
                    .is_some_and(|t| t.starts_with("Stop far was NOT delivered: "))
            },
        )
        .await;
    assert!(said.as_str().unwrap().contains("failsafe"), "{said}");
    page.shot("stop-not-delivered").await;
    far.restart();
    page.wait_text("#link-badge", 15, "far back", |t| t == "connected")
        .await;
    page.wait_eq(
        "return window.waylink.scene.mission.length",
        10,
        "no mission on the rebooted robot",
        json!(0),
    )
    .await;
    let status = page.daemon.robot("far");
    assert!(status["mission"]["mission_id"].is_null(), "{status}");
    let state = page.text("#path-state").await;
    assert!(
        state.contains("upload again") && !state.contains("the robot's mission"),
        "{state}"
    );
    assert_eq!(
        page.js("return [document.getElementById('start').disabled, document.getElementById('upload').disabled]")
            .await,
        json!([true, false])
    );
    page.shot("after-reboot").await;
    assert_eq!(page.audit().await, json!([]), "axe-core after the reboot");
    page.close().await;
}

/// Waits up to 10 s until `robot`'s trail on the page has more than `points` points.
async fn wait_trail(page: &Page, robot: &str, points: f64, what: &str) {
    page.wait_js(
        &format!("return window.waylink.robot('{robot}').trailPoints"),
        10,
        what,
        |v| v.as_f64().unwrap_or(0.0) > points,
    )
    .await;
}

/// Runs the rectangle on `emu` (10 times real time) from (200, 200) to completion.
async fn run_rectangle(page: &Page) {
    let rectangle = json!({ "waypoints": [{"x":200,"y":200},{"x":600,"y":200},{"x":600,"y":500},{"x":200,"y":500},{"x":200,"y":200}] });
    let (code, answer) = page.daemon.put_json("/api/robots/emu/mission", &rectangle);
    assert_eq!(code, 202, "{answer}");
    page.daemon
        .wait_robot("emu", Duration::from_secs(10), "ready", |s| {
            s["mission"]["state"] == "ready"
        });
    let (code, answer) = page.daemon.post("/api/robots/emu/start");
    assert_eq!(code, 200, "{answer}");
    page.daemon
        .wait_robot("emu", Duration::from_secs(30), "completed", |s| {
            s["mission"]["state"] == "completed"
        });
}

/// The robot's failsafe setting shown; obstacles placed after a run clear the trails of the
/// robots that stand idle, so no old trail is drawn through them, while a robot that drives
/// keeps its live trail. (The old page kept the previous run's trail drawn through newly placed
/// obstacles.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn obstacles_placed_after_a_run_clear_the_idle_robots_trails() {
    let Some((_dir, launched)) = two_robots_page("trail-obstacles", 1280, 800).await else {
        return;
    };
    let page = &launched.page;
    // The link panel shows the failsafe setting the robot's hello reports.
    page.wait_js(
        "return document.querySelector('#link-panel dd[data-field=failsafe]')?.textContent",
        5,
        "the failsafe setting",
        |v| *v == json!("stops after 3.0 s of silence"),
    )
    .await;
    run_rectangle(page).await;
    wait_trail(page, "emu", 10.0, "the run's trail").await;
    // The paper's obstacles put in: the finished run's trail goes (the robot standing there
    // starts a new one at its spot).
    page.click("#example-plan").await;
    page.wait_js(
        "return [window.waylink.scene.obstacles.length, window.waylink.robot('emu').trailPoints]",
        5,
        "the obstacles in and the old trail gone",
        |v| v[0].as_f64().unwrap_or(0.0) > 0.0 && v[1].as_f64().is_some_and(|n| n <= 1.0),
    )
    .await;
    // A robot that drives keeps its trail when an obstacle is placed.
    let (code, answer) = page.daemon.put_json(
        "/api/robots/emu/mission?from=robot",
        &json!({ "waypoints": [{"x": 600, "y": 200}, {"x": 600, "y": 600}] }),
    );
    assert_eq!(code, 202, "{answer}");
    page.daemon
        .wait_robot("emu", Duration::from_secs(10), "ready", |s| {
            s["mission"]["state"] == "ready"
        });
    let (code, answer) = page.daemon.post("/api/robots/emu/start");
    assert_eq!(code, 200, "{answer}");
    wait_trail(page, "emu", 3.0, "a live trail").await;
    let (code, answer) = page.daemon.post("/api/robots/emu/pause");
    assert_eq!(code, 200, "{answer}");
    page.wait_text("#mission-state", 10, "paused", |t| t == "paused")
        .await;
    page.click("#clear-obstacles").await;
    page.click("#example-plan").await;
    let kept = page
        .js("return window.waylink.robot('emu').trailPoints")
        .await;
    assert!(
        kept.as_f64().unwrap_or(0.0) > 3.0,
        "the paused robot's trail: {kept}"
    );
    page.close().await;
}

/// Where the run row's button is on the screen, with the run row scrolled to the middle.
const RUN_ROW_TOP: &str = "const b = document.querySelector('#runs-table button[data-run]'); return b.getBoundingClientRect().top;";

/// Shows the first run of the runs table, as an operator does; answers how far its row moved on
/// the screen meanwhile, px.
async fn show_first_run(page: &Page) -> f64 {
    page.js(
        "document.querySelector('#runs-table button[data-run]').scrollIntoView({block: 'center'})",
    )
    .await;
    let before = num(&page.js(RUN_ROW_TOP).await);
    page.click("#runs-table button[data-run]").await;
    page.wait_eq(
        "return window.waylink.charts().run",
        10,
        "the run's charts",
        json!(true),
    )
    .await;
    num(&page.js(RUN_ROW_TOP).await) - before
}

/// The id of the element after the charts in the document (the focus order): `side` when the
/// charts come before the side panel.
const AFTER_CHARTS: &str =
    "return document.getElementById('charts').nextElementSibling?.id ?? null";

/// One timeline: the scrubber moves the ghost robot and a playhead on both charts; on a phone
/// the scrubber sits just under the arena and the charts just under the scrubber, before the
/// side panel (in the document too, so the focus follows), without moving what is on the
/// screen; laptop and wall screens keep their one-screen layout. (The old page drew no
/// playhead, and on a phone kept the charts below the whole side panel, about 1100 px from the
/// arena and the scrubber.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_replay_scrubber_drives_a_playhead_on_every_chart() {
    let Some((_dir, launched)) = two_robots_page("replay", 390, 844).await else {
        return;
    };
    let page = &launched.page;
    run_rectangle(page).await;
    page.wait_js(
        "return document.querySelectorAll('#runs-table button[data-run]').length",
        10,
        "a run row",
        |v| num(v) >= 1.0,
    )
    .await;
    let reached = page
        .js("return document.querySelector('#runs-table tbody tr td:nth-child(2)').textContent")
        .await;
    assert_eq!(
        reached,
        json!("4 of 4"),
        "the runs table counts as the run does"
    );
    // Live, the charts follow the side panel; with a run shown they come before it.
    assert_eq!(page.js(AFTER_CHARTS).await, json!(null));
    let moved = show_first_run(page).await;
    assert!(
        moved.abs() < 1.0,
        "the run row moved {moved} px on the screen"
    );
    page.set_value("#replay-scrubber", "500").await;
    let t = page
        .wait_js(
            "return window.waylink.scene.run?.replay?.t ?? null",
            5,
            "the ghost",
            |v| num(v) > 0.0,
        )
        .await;
    let heads = page
        .wait_js(
            "return window.waylink.charts().playhead",
            5,
            "the playheads",
            |v| v[0] == t && v[1] == t,
        )
        .await;
    assert_eq!(heads, json!([t, t]));
    // On the phone, the scrubber sits just under the arena, the first chart just under the
    // scrubber: with the scrubber in the middle of the screen, the arena's lower half, the
    // scrubber and the whole first chart are on it.
    let m = page
        .js(
            "document.getElementById('replay-scrubber').scrollIntoView({block: 'center'});
             const r = (id) => document.getElementById(id).getBoundingClientRect();
             const [arena, scrubber, cte] = [r('arena'), r('replay-scrubber'), r('chart-cte')];
             return { arena: scrubber.top - arena.bottom, chart: cte.top - scrubber.bottom,
                      arenaMiddle: arena.top + arena.height / 2, chartBottom: cte.bottom, screen: window.innerHeight };",
        )
        .await;
    eprintln!("replay on the phone: {m}");
    assert!(
        num(&m["arena"]) >= 0.0 && num(&m["arena"]) < 120.0,
        "the scrubber is {} px below the arena: {m}",
        m["arena"]
    );
    assert!(
        num(&m["chart"]) >= 0.0 && num(&m["chart"]) < 120.0,
        "the first chart is {} px below the scrubber: {m}",
        m["chart"]
    );
    assert!(
        num(&m["arenaMiddle"]) >= 0.0 && num(&m["chartBottom"]) <= num(&m["screen"]),
        "the arena's lower half, the scrubber and the first chart are not on one screen: {m}"
    );
    assert_eq!(
        page.js(AFTER_CHARTS).await,
        json!("side"),
        "the charts before the side panel in the document"
    );
    page.shot("playhead").await;
    assert_eq!(
        page.audit().await,
        json!([]),
        "axe-core, a replay on the phone"
    );
    // Cleared, the charts go back after the side panel, and the screen stays where it was.
    page.js("document.getElementById('run-clear').scrollIntoView({block: 'center'})")
        .await;
    let before = num(&page.js(RUN_ROW_TOP).await);
    page.click("#run-clear").await;
    page.wait_eq(
        "return window.waylink.charts().playhead",
        5,
        "no playhead",
        json!([null, null]),
    )
    .await;
    let moved = num(&page.js(RUN_ROW_TOP).await) - before;
    assert!(
        moved.abs() < 1.0,
        "the run row moved {moved} px on the screen"
    );
    assert_eq!(page.js(AFTER_CHARTS).await, json!(null));
    // Laptop and wall: a run shown keeps everything on one screen, the charts beside the side
    // panel where they were.
    for (width, height) in [(1280, 800), (1920, 1080)] {
        page.viewport(width, height).await;
        page.js("window.scrollTo(0, 0)").await;
        let charts = "return document.getElementById('charts').getBoundingClientRect().toJSON()";
        let live = page.js(charts).await;
        show_first_run(page).await;
        let m = page
            .js(
                "const r = (id) => document.getElementById(id).getBoundingClientRect();
                 return { scrollHeight: document.documentElement.scrollHeight, scrubber: r('replay-scrubber').bottom,
                          charts: r('charts').toJSON(), after: document.getElementById('charts').nextElementSibling?.id ?? null };",
            )
            .await;
        let h = f64::from(height);
        assert!(
            num(&m["scrollHeight"]) <= h + 0.5 && num(&m["scrubber"]) <= h,
            "{width}×{height}: {m}"
        );
        assert_eq!(
            (&m["charts"], &m["after"]),
            (&live, &json!(null)),
            "{width}×{height}: the charts moved"
        );
        page.shot(&format!("replay-{width}x{height}")).await;
        assert_eq!(
            page.audit().await,
            json!([]),
            "axe-core, a replay at {width}×{height}"
        );
        page.click("#run-clear").await;
        page.wait_eq(
            "return window.waylink.charts().run",
            5,
            "the run cleared",
            json!(false),
        )
        .await;
    }
    page.close().await;
}

/// The numbers are the operator's: a start the daemon added is "start" and the operator's
/// waypoints keep their numbers; coordinates at 0.1 mm; a refused start in the operator's words
/// (the old page renumbered every waypoint, showed f32 digits such as 196.399993, and said
/// `?from=robot`).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_numbers_shown_are_the_ones_entered() {
    let Some((dir, launched)) = two_robots_page("numbers", 1280, 800).await else {
        return;
    };
    let page = &launched.page;
    page.open_panel("#waypoint-table").await;
    // The robot at (200, 200); the path begins far from it, at a point f32 cannot carry.
    let path = "x,y\n500.3,196.4\n700.1,300.7\n";
    page.import("far-start.csv", path, &dir.0).await;
    page.wait_text("#path-summary", 5, "imported", |t| {
        t.starts_with("2 waypoints")
    })
    .await;
    page.click("#upload").await;
    page.wait_text("#mission-state", 10, "ready", |t| t == "ready")
        .await;
    page.wait_text("#path-state", 10, "uploaded", |t| {
        t == "the robot's mission"
    })
    .await;
    let names = "return [[...document.querySelectorAll('#waypoint-table tbody tr')].map((tr) => [tr.cells[0].textContent, ...[...tr.querySelectorAll('input')].map((i) => i.value)]),
                         [0, 1, 2].map(window.waylink.scene.missionLabel), document.getElementById('path-state').textContent]";
    let expected = json!([
        [
            ["start", "200", "200"],
            ["0", "500.3", "196.4"],
            ["1", "700.1", "300.7"]
        ],
        ["start", "0", "1"],
        "the robot's mission"
    ]);
    assert_eq!(
        page.js(names).await,
        expected,
        "the added start and the operator's numbers, at 0.1 mm"
    );
    // The same after a reload: from what the daemon reports of the mission (the old page
    // remembered the added start only until a reload, then numbered it 0).
    page.load(&["emu", "twin"]).await;
    page.open_panel("#waypoint-table").await;
    page.wait_eq(names, 10, "the names after a reload", expected)
        .await;
    // A dense plan: 35 waypoints 4 mm apart. Numbers that would overlap are left out; the
    // first and the last are written.
    let dense: String = (0..35)
        .map(|i| format!("{},{}\n", 300 + 4 * i, 700 + (i % 2)))
        .collect();
    page.import("dense.csv", &format!("x,y\n{dense}"), &dir.0)
        .await;
    let numbers = page
        .wait_js(
            "return window.waylink.drawn.numbers",
            5,
            "the dense path drawn",
            |v| num(v) >= 2.0 && num(v) < 35.0,
        )
        .await;
    assert!(
        num(&numbers) <= 12.0,
        "{numbers} numbers written for 35 points 4 mm apart"
    );
    page.shot("dense").await;
    page.click("#undo").await;
    page.wait_text("#path-state", 10, "the mission again", |t| {
        t == "the robot's mission"
    })
    .await;
    // A start from elsewhere is refused in the operator's words.
    let (code, _) = http(
        &page.daemon.addr,
        "POST",
        "/api/robots/emu/pose",
        Some("application/json"),
        br#"{"x":420,"y":520,"theta":0}"#,
    )
    .unwrap();
    assert_eq!(code, 200);
    page.wait_eq(
        "return document.getElementById('start').disabled",
        5,
        "start enabled",
        json!(false),
    )
    .await;
    page.click("#start").await;
    let said = page
        .wait_js(
            "return window.waylink.messages.map((m) => m.text).join(' ')",
            5,
            "the refusal",
            |v| {
                v.as_str()
                    .is_some_and(|t| t.starts_with("Start emu refused: "))
            },
        )
        .await;
    let said = said.as_str().unwrap();
    assert!(
        !said.contains("?from=") && said.contains("\"Start emu from where it is\""),
        "{said}"
    );
    page.close().await;
}

/// The keyboard alone makes a path: arrows move the keyboard cursor, A adds a waypoint there;
/// after a table edit Tab moves on to the next cell. (The old page had no key that adds a
/// waypoint, and a table edit dropped the focus to the page.)
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_keyboard_adds_waypoints_and_keeps_the_focus_in_the_table() {
    let Some((_dir, launched)) = two_robots_page("keyboard", 1280, 800).await else {
        return;
    };
    let page = &launched.page;
    page.key_on("#arena", "a").await;
    page.wait_eq(
        "return window.waylink.scene.draft.length",
        5,
        "a waypoint by key",
        json!(1),
    )
    .await;
    let first = page.scene("s.draft[0]").await;
    page.key_on("#arena", &Key::Right).await;
    page.key_on("#arena", "a").await;
    let second = page
        .wait_js(
            "return window.waylink.scene.draft[1] ?? null",
            5,
            "a second waypoint",
            |v| v.is_object(),
        )
        .await;
    assert!(
        (num(&second["x"]) - num(&first["x"]) - 10.0).abs() < 0.01 && second["y"] == first["y"],
        "{first} then {second}"
    );
    // A table edit, then Tab: the focus goes on to the next cell.
    page.open_panel("#waypoint-table").await;
    let x = "#waypoint-table input[data-field='0-x']";
    page.js(&format!(
        "const e = document.querySelector({x:?}); e.focus(); e.select();"
    ))
    .await;
    page.client
        .find(Locator::Css(x))
        .await
        .unwrap()
        .send_keys(&format!("123{}", Key::Tab))
        .await
        .unwrap();
    page.wait_js(
        "return window.waylink.scene.draft[0].x",
        5,
        "the edit",
        |v| num(v) == 123.0,
    )
    .await;
    assert_eq!(
        page.js("return document.activeElement.dataset.field ?? document.activeElement.tagName")
            .await,
        json!("0-y")
    );
    page.close().await;
}

/// The calibration panel walks an operator through UMBmark: Begin where the robot stands, a
/// drawing of both squares, the start mark and, once a run ended, the two tapes from the walls
/// to where the robot stopped; each measured point entered (filled in from the emulator's true
/// pose, its track width 2 % off), the result shown, Apply. The panel's steps pass axe at zero
/// critical or serious violations.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_calibration_panel_walks_through_umbmark_with_a_drawing_of_what_to_measure() {
    let dir = TempDir::new("browser-calibration");
    let robots = ["emu=emulator:speed=50,telemetry_hz=50,track_width_error=0.02".to_string()];
    let Some(launched) = launch(&dir.0, &robots, "calibration").await else {
        return;
    };
    let page = &launched.page;
    page.viewport(1280, 800).await;
    let (code, _) = http(
        &page.daemon.addr,
        "POST",
        "/api/robots/emu/pose",
        Some("application/json"),
        br#"{"x":500,"y":800,"theta":0}"#,
    )
    .unwrap();
    assert_eq!(code, 200);
    page.load_fresh(&["emu"]).await;
    page.open_panel("#calibration-begin").await;
    page.wait_text("#calibration-step", 5, "no calibration yet", |t| {
        t.starts_with("No calibration yet")
    })
    .await;
    assert_eq!(page.text("#calibration-begin").await, "Begin on emu");
    page.set_value("#calibration-runs", "2").await;
    page.click("#calibration-begin").await;
    page.wait_text("#calibration-step", 5, "the first run", |t| {
        t.starts_with("Calibration 1: Run 1 of 4 (clockwise)")
    })
    .await;
    let drawn = page
        .js("return [...document.querySelectorAll('#calibration-figure [data-direction], #calibration-figure [data-part]')].map((e) => e.dataset.direction || e.dataset.part)")
        .await;
    assert_eq!(
        drawn,
        json!(["cw", "ccw", "start", "start-label"]),
        "the squares and the start mark"
    );
    assert_eq!(page.audit().await, json!([]), "axe at the first run");
    for run in 1..=4 {
        assert_eq!(
            page.text("#calibration-run").await,
            format!("Drive run {run} on emu")
        );
        page.click("#calibration-run").await;
        page.wait_js(
            "return !document.getElementById('calibration-measure').hidden",
            30,
            "the measurement asked for",
            |v| *v == json!(true),
        )
        .await;
        let tapes = page
            .js("return ['tape-x', 'tape-y'].map((p) => !!document.querySelector(`#calibration-figure [data-part=${p}]`))")
            .await;
        assert_eq!(tapes, json!([true, true]), "the tapes to lay, run {run}");
        if run == 1 {
            page.shot("measure").await;
            assert_eq!(page.audit().await, json!([]), "axe while measuring");
        }
        // The emulator's true pose stands in for the tape.
        page.wait_js(
            "return !document.getElementById('calibration-fill').hidden",
            5,
            "the emulator's fill-in offered",
            |v| *v == json!(true),
        )
        .await;
        page.click("#calibration-fill").await;
        page.wait_js(
            "return document.getElementById('calibration-x').value !== ''",
            5,
            "the true pose filled in",
            |v| *v == json!(true),
        )
        .await;
        page.click("#calibration-enter").await;
        page.wait_js(
            "return document.getElementById('calibration-measure').hidden",
            5,
            "the measurement taken",
            |v| *v == json!(true),
        )
        .await;
    }
    page.wait_text("#calibration-step", 5, "the result", |t| {
        t.contains("Every run is measured")
    })
    .await;
    let result = page.text("#calibration-result").await;
    assert!(
        result.contains("E_b (track width error)") && result.contains("track width54.000 → "),
        "{result}"
    );
    assert!(page.displayed("#calibration-apply").await);
    assert_eq!(page.audit().await, json!([]), "axe with the result");
    page.click("#calibration-apply").await;
    page.wait_text("#calibration-step", 10, "applied", |t| {
        t.contains("Applied")
    })
    .await;
    let (_, params) = page.daemon.get("/api/robots/emu/params").unwrap();
    assert!(num(&params["track_width"]) > 54.0, "{params}");
    page.shot("applied").await;
    assert_eq!(page.js("return window.waylink.errors").await, json!([]));
    page.close().await;
}

/// On a desktop nothing moves when the link banner or a plan's result appears: the arena keeps
/// its place and size (the old page pushed everything down for the banner, and at 1920 px the
/// plan's text wrapped into a third toolbar row and re-fitted the arena).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn no_layout_shift_when_the_banner_or_a_plan_result_appears_on_a_desktop() {
    for (width, height) in [(1280, 800), (1920, 1080)] {
        let Some((_dir, launched)) =
            two_robots_page(&format!("shift-{width}"), width, height).await
        else {
            return;
        };
        let page = &launched.page;
        let rect = "return ['arena', 'side', 'charts'].map((id) => document.getElementById(id).getBoundingClientRect().toJSON())";
        let before = page.js(rect).await;
        page.click("#example-plan").await;
        page.wait_text("#plan-result", 10, "planned", |t| t.contains("waypoints,"))
            .await;
        // The banner as the link panel shows it when the link is lost, measured in the same
        // script: the link panel's next refresh hides it again, since this link is up.
        let shown = page
            .js(&format!("const b = document.getElementById('lost-banner'); document.getElementById('lost-text').textContent = 'emu: link lost: no frame for 3.0 s — showing the last known pose and state. Stop is still sent; the page says if it was not delivered.'; b.hidden = false; {rect}.concat([document.getElementById('banner-stop').checkVisibility()])"))
            .await;
        let mut expected = before.as_array().unwrap().clone();
        expected.push(json!(true));
        assert_eq!(
            shown,
            json!(expected),
            "{width}×{height}: the layout moved, or the banner's Stop is not shown"
        );
        page.close().await;
    }
}

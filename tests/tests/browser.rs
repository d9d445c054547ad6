//! The browser UI in headless Chromium (Debian's `chromium` and `chromium-driver`), driven
//! through WebDriver against a real `waylinkd`: load the page, add waypoints by clicking the
//! arena, upload, start, watch the robot move and the run appear in the table; import a CSV;
//! see the error for an invalid path; plan around obstacles; see the parameters form built from
//! the daemon's parameter table refuse, apply and reset values; see the lost-link warning when
//! a robot's link goes away.
//! Screenshots of each step go to `target/browser-screenshots/`. Without Chromium the test
//! says so and passes, except in CI (`CI=true`), where a missing browser is a failure.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use fantoccini::actions::{InputSource, MOUSE_BUTTON_LEFT, MouseActions, PointerAction};
use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::json;
use waylink_e2e::*;

const CHROMIUM: &str = "/usr/bin/chromium";
const CHROMEDRIVER: &str = "/usr/bin/chromedriver";

fn browser_available() -> bool {
    let found = Path::new(CHROMIUM).exists() && Path::new(CHROMEDRIVER).exists();
    if !found {
        let message = "Chromium or chromedriver is missing (run scripts/install-test-deps.sh): browser tests NOT RUN";
        assert!(std::env::var("CI").as_deref() != Ok("true"), "{message}");
        eprintln!("\n!!!!!!!!!! {message} !!!!!!!!!!\n");
    }
    found
}

fn screenshots_dir() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../target/browser-screenshots");
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

async fn shot(client: &Client, name: &str) {
    let png = client.screenshot().await.unwrap();
    std::fs::write(screenshots_dir().join(format!("{name}.png")), png).unwrap();
}

async fn text(client: &Client, css: &str) -> String {
    client
        .find(Locator::Css(css))
        .await
        .unwrap()
        .text()
        .await
        .unwrap()
}

/// Polls `css`'s text until `pred` holds, within `secs`.
async fn wait_text(
    client: &Client,
    css: &str,
    secs: u64,
    what: &str,
    pred: impl Fn(&str) -> bool,
) -> String {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(secs);
    loop {
        let t = text(client, css).await;
        if pred(&t) {
            return t;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "{what}: `{css}` still says {t:?} after {secs} s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

async fn js(client: &Client, script: &str) -> serde_json::Value {
    client.execute(script, vec![]).await.unwrap()
}

/// Polls `script`'s result until `pred` holds, within `secs`.
async fn wait_js(
    client: &Client,
    script: &str,
    secs: u64,
    what: &str,
    pred: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = tokio::time::Instant::now() + Duration::from_secs(secs);
    loop {
        let value = js(client, script).await;
        if pred(&value) {
            return value;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "{what}: `{script}` still gives {value} after {secs} s"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// The numbers in a JSON array (integers and floats alike).
fn numbers(value: &serde_json::Value) -> Vec<Option<f64>> {
    value
        .as_array()
        .map_or_else(Vec::new, |a| a.iter().map(|v| v.as_f64()).collect())
}

async fn click(client: &Client, css: &str) {
    client
        .find(Locator::Css(css))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
}

async fn type_into(client: &Client, css: &str, text: &str) {
    let input = client.find(Locator::Css(css)).await.unwrap();
    input.clear().await.unwrap();
    input.send_keys(text).await.unwrap();
}

const FORM_VALUES: &str =
    "return [...document.querySelectorAll('#params-form input')].map((i) => Number(i.value))";

async fn click_canvas(client: &Client, x: f64, y: f64) {
    let canvas = client.find(Locator::Css("#arena")).await.unwrap();
    let actions = MouseActions::new("mouse".into())
        .then(PointerAction::MoveToElement {
            element: canvas,
            duration: None,
            x,
            y,
        })
        .then(PointerAction::Down {
            button: MOUSE_BUTTON_LEFT,
        })
        .then(PointerAction::Up {
            button: MOUSE_BUTTON_LEFT,
        });
    client.perform_actions(actions).await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_ground_station_page_flies_a_robot() {
    if !browser_available() {
        return;
    }
    let dir = TempDir::new("browser");
    // A second robot on TCP, served by an emulator process the test kills to cut the link.
    let tcp_port = free_port();
    let mut tcp_robot = Emulator::start(
        &["--tcp", &format!("127.0.0.1:{tcp_port}")],
        &dir.0.join("tcp-robot.log"),
    );
    let daemon = Daemon::start(
        &dir.0,
        &[
            "emu=emulator:speed=20,telemetry_hz=100".to_string(),
            format!("far=tcp:127.0.0.1:{tcp_port}"),
        ],
    );
    daemon.wait_robot("emu", Duration::from_secs(10), "connected", |s| {
        s["link"] == "connected"
    });
    daemon.wait_robot("far", Duration::from_secs(10), "connected", |s| {
        s["link"] == "connected"
    });

    let driver_port = free_port();
    let _driver = Process(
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
        serde_json::json!({
            "binary": CHROMIUM,
            "args": [
                "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                "--disable-background-networking", "--disable-component-update", "--disable-sync",
                "--window-size=1280,800", format!("--user-data-dir={}", profile.0.display()),
            ],
            "excludeSwitches": ["enable-logging"],
        }),
    );
    caps.insert(
        "goog:loggingPrefs".into(),
        serde_json::json!({ "browser": "ALL" }),
    );
    let client = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{driver_port}"))
        .await
        .expect("cannot start Chromium through chromedriver");
    let url = format!("http://{}/", daemon.addr);
    client.goto(&url).await.unwrap();

    // 1. The page loads and shows the robot connected.
    wait_text(&client, "#link-badge", 10, "link badge", |t| {
        t == "connected"
    })
    .await;
    wait_text(&client, "#ws-state", 10, "telemetry", |t| {
        t.ends_with("live")
    })
    .await;
    shot(&client, "01-loaded").await;

    // The parameters form: the entries of the daemon's table, with the robot's values.
    let (_, table) = daemon.get("/api/params").unwrap();
    let table = table["table"].as_array().unwrap().clone();
    assert_eq!(table.len(), 9);
    let name = |p: &serde_json::Value| p["name"].as_str().unwrap().to_string();
    let labels: Vec<_> = table
        .iter()
        .map(|p| serde_json::json!([p["label"], format!("param-{}", name(p))]))
        .collect();
    wait_js(
        &client,
        "return [...document.querySelectorAll('#params-form label')].map((l) => [l.textContent, l.htmlFor])",
        10,
        "the form's labels",
        |v| *v == serde_json::json!(labels),
    )
    .await;
    let (_, current) = daemon.get("/api/robots/emu/params").unwrap();
    let values: Vec<_> = table.iter().map(|p| current[name(p)].as_f64()).collect();
    assert!(values.iter().all(Option::is_some), "{current}");
    wait_js(&client, FORM_VALUES, 10, "the robot's values", |v| {
        numbers(v) == values
    })
    .await;

    // 2. Waypoints by clicking the arena.
    for (x, y) in [
        (-250.0, 120.0),
        (150.0, 120.0),
        (150.0, -80.0),
        (-250.0, -80.0),
    ] {
        click_canvas(&client, x, y).await;
    }
    assert_eq!(text(&client, "#path-count").await, "4 waypoints");
    assert_eq!(text(&client, "#path-error").await, "");
    shot(&client, "02-path-drawn").await;

    // 3. Upload, then start.
    client
        .find(Locator::Css("#upload"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_text(&client, "#mission-state", 10, "mission ready", |t| {
        t == "ready"
    })
    .await;
    wait_text(&client, "#upload-text", 5, "upload text", |t| {
        t.starts_with("uploaded in")
    })
    .await;
    // The first click lies far from the robot: "from the robot" (checked by default) makes
    // the robot's position the mission's first waypoint, so the start is allowed.
    let (_, mission) = daemon.get("/api/robots/emu/mission").unwrap();
    let waypoints = mission["waypoints"].as_array().unwrap();
    assert_eq!(waypoints.len(), 5, "{mission}");
    assert_eq!(waypoints[0], json!({"x": 200.0, "y": 200.0}), "{mission}");
    let before = js(&client, "return document.body.dataset.pose || ''").await;
    client
        .find(Locator::Css("#start"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    wait_text(&client, "#mission-state", 10, "mission running", |t| {
        t == "running" || t == "completed"
    })
    .await;
    wait_text(
        &client,
        "#command-log li",
        10,
        "the start in the command log",
        |t| t.ends_with("start done"),
    )
    .await;

    // 4. The drawn pose changes, then the run completes and appears in the table.
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    loop {
        let now = js(&client, "return document.body.dataset.pose || ''").await;
        if now != before && now != "" {
            break;
        }
        assert!(
            tokio::time::Instant::now() < deadline,
            "the robot's drawn pose did not change"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    shot(&client, "03-running").await;
    wait_text(&client, "#mission-state", 60, "mission completed", |t| {
        t == "completed"
    })
    .await;
    let row = wait_text(&client, "#runs-table tbody tr", 10, "a run row", |t| {
        t.contains("completed")
    })
    .await;
    let cells: Vec<&str> = row.split_whitespace().collect();
    let cte: f64 = cells[cells.len() - 4]
        .parse()
        .expect("cross-track error cell");
    assert!(cte > 0.0 && cte < 50.0, "run row {row:?}");
    let trail = js(&client, "return window.waylink.state.trail.length").await;
    assert!(trail.as_u64().unwrap() > 10, "trail {trail}");
    client
        .find(Locator::Css("#runs-table tbody tr"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let overlay = js(
        &client,
        "return window.waylink.state.overlay ? window.waylink.state.overlay.track.length : 0",
    )
    .await;
    let overlay = if overlay.as_u64() == Some(0) {
        tokio::time::sleep(Duration::from_millis(500)).await;
        js(
            &client,
            "return window.waylink.state.overlay ? window.waylink.state.overlay.track.length : 0",
        )
        .await
    } else {
        overlay
    };
    assert!(
        overlay.as_u64().unwrap() > 10,
        "clicking a run overlays its track: {overlay}"
    );
    shot(&client, "04-run-in-table").await;

    // 5. Import a CSV.
    let csv = dir.0.join("path.csv");
    std::fs::write(&csv, "x,y\n100,100\n400,100\n400,300\n").unwrap();
    client
        .find(Locator::Css("#import-file"))
        .await
        .unwrap()
        .send_keys(&csv.display().to_string())
        .await
        .unwrap();
    wait_text(&client, "#path-count", 5, "imported path", |t| {
        t == "3 waypoints"
    })
    .await;
    shot(&client, "05-imported").await;

    // 6. An invalid path is refused with the reason, and cannot be uploaded.
    let bad = dir.0.join("bad.csv");
    std::fs::write(&bad, "x,y\n100,100\n400,100\n400,100\n").unwrap();
    client
        .find(Locator::Css("#import-file"))
        .await
        .unwrap()
        .send_keys(&bad.display().to_string())
        .await
        .unwrap();
    let error = wait_text(&client, "#path-error", 5, "path error", |t| !t.is_empty()).await;
    assert!(error.contains("waypoint 2 repeats waypoint 1"), "{error}");
    assert!(
        !client
            .find(Locator::Css("#upload"))
            .await
            .unwrap()
            .is_enabled()
            .await
            .unwrap()
    );
    shot(&client, "06-invalid-path").await;

    // 7. The planner: the paper's obstacles, Plan, and the path editor holds the result.
    client
        .find(Locator::Css("#example-plan"))
        .await
        .unwrap()
        .click()
        .await
        .unwrap();
    let result = wait_text(&client, "#plan-result", 10, "plan result", |t| {
        t.contains("waypoints,")
    })
    .await;
    let planned: usize = result.split_whitespace().next().unwrap().parse().unwrap();
    assert!(planned > 10, "{result}");
    assert_eq!(
        text(&client, "#path-count").await,
        format!("{planned} waypoints")
    );
    let obstacles = js(&client, "return window.waylink.state.obstacles.length").await;
    assert_eq!(obstacles, serde_json::json!(4));
    shot(&client, "07-planned").await;

    // 7b. Parameters: the form refuses a value outside the table's range, applies values
    // inside it, and "Paper defaults" shows the table's defaults.
    click(&client, "#params-panel summary").await;
    type_into(&client, "#param-d_t", "0").await;
    click(&client, "#apply-params").await;
    wait_text(&client, "#api-error", 5, "the form's refusal", |t| {
        t.contains("d_t must be in (0, 500] mm")
    })
    .await;
    type_into(&client, "#param-d_t", "30").await;
    type_into(&client, "#param-v_max", "45").await;
    click(&client, "#apply-params").await;
    wait_text(&client, "#params-result", 10, "parameters applied", |t| {
        t == "applied"
    })
    .await;
    let (_, current) = daemon.get("/api/robots/emu/params").unwrap();
    assert_eq!(
        (current["d_t"].as_f64(), current["v_max"].as_f64()),
        (Some(30.0), Some(45.0)),
        "{current}"
    );
    shot(&client, "07b-params-applied").await;
    click(&client, "#default-params").await;
    let defaults: Vec<_> = table.iter().map(|p| p["default"].as_f64()).collect();
    wait_js(&client, FORM_VALUES, 5, "the table's defaults", |v| {
        numbers(v) == defaults
    })
    .await;

    // 8. The lost-link warning: switch to the TCP robot and kill its emulator.
    client.execute("const p = document.getElementById('robot-picker'); p.value = 'far'; p.dispatchEvent(new Event('change'));", vec![]).await.unwrap();
    wait_text(&client, "#link-badge", 10, "far connected", |t| {
        t == "connected"
    })
    .await;
    tcp_robot.process.kill();
    let banner = wait_text(&client, "#lost-banner", 10, "lost-link banner", |t| {
        t.starts_with("Link")
    })
    .await;
    assert!(
        banner.contains("error") || banner.contains("lost"),
        "{banner}"
    );
    assert!(
        client
            .find(Locator::Css("#lost-banner"))
            .await
            .unwrap()
            .is_displayed()
            .await
            .unwrap()
    );
    shot(&client, "08-link-lost").await;

    // No errors in the browser console along the way.
    let errors = js(&client, "return window.waylink.errors").await;
    assert_eq!(errors, serde_json::json!([]), "errors in the page");
    client.close().await.unwrap();
}

//! Attacks from a browser: cross-site requests that would drive the robot, DNS rebinding (a
//! foreign `Host`), and the token's handling (only on upgrades in the query, percent-decoded).

mod common;

use axum::body::Body;
use axum::http::{Method, StatusCode};
use common::*;
use futures_util::StreamExt;
use waylinkd::session::status::MissionStateView;

use tokio_tungstenite::tungstenite::client::IntoClientRequest;

async fn ready(d: &TestDaemon) {
    d.connected("emu").await;
    let (status, body) = d.put_json("/api/robots/emu/mission", &rectangle()).await;
    assert_eq!(status, StatusCode::ACCEPTED, "{body}");
    d.wait_for("emu", 10, "ready", |s| {
        s.mission.state == MissionStateView::Ready
    })
    .await;
}

#[tokio::test]
async fn a_page_of_another_site_cannot_drive_the_robot() {
    let d = TestDaemon::emulated().await;
    ready(&d).await;
    for headers in [
        &[
            ("origin", "https://evil.example"),
            ("sec-fetch-site", "cross-site"),
            ("content-type", "text/plain"),
        ][..],
        &[("origin", "https://evil.example")],
        &[("sec-fetch-site", "cross-site")],
        &[("origin", "http://localhost:3000")],
        &[("origin", "null")],
    ] {
        for route in ["start", "stop", "pause", "resume"] {
            let (status, body) = d
                .call_with(
                    Method::POST,
                    &format!("/api/robots/emu/{route}"),
                    headers,
                    Body::empty(),
                )
                .await;
            assert_eq!(status, StatusCode::FORBIDDEN, "{route} {headers:?}: {body}");
            assert!(
                body["error"]
                    .as_str()
                    .unwrap()
                    .contains("a page of another site may not change anything"),
                "{body}"
            );
        }
    }
    let (status, _) = d
        .call_with(
            Method::PUT,
            "/api/robots/emu/mission",
            &[
                ("origin", "https://evil.example"),
                ("content-type", "application/json"),
            ],
            rectangle().to_string(),
        )
        .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    let (status, _) = d
        .call_with(
            Method::DELETE,
            "/api/runs/00000000000000000000000000000000",
            &[("sec-fetch-site", "cross-site")],
            Body::empty(),
        )
        .await;
    assert_eq!(status, StatusCode::FORBIDDEN);
    assert_eq!(
        d.session("emu").status().mission.state,
        MissionStateView::Ready
    );
    // Reading stays open (the browser's same-origin policy guards the answer), and the
    // daemon's own page may change things.
    let (status, _) = d
        .call_with(
            Method::GET,
            "/api/robots/emu",
            &[
                ("origin", "https://evil.example"),
                ("sec-fetch-site", "cross-site"),
            ],
            Body::empty(),
        )
        .await;
    assert_eq!(status, StatusCode::OK);
    let own = format!("http://{}", d.addr);
    let (status, body) = d
        .call_with(
            Method::POST,
            "/api/robots/emu/start",
            &[("origin", &own), ("sec-fetch-site", "same-origin")],
            Body::empty(),
        )
        .await;
    assert_eq!(status, StatusCode::OK, "{body}");
}

#[tokio::test]
async fn a_foreign_host_is_misdirected() {
    let d = TestDaemon::emulated().await;
    ready(&d).await;
    let port = d.addr.port();
    let evil = format!("evil.example:{port}");
    for (method, uri) in [
        (Method::GET, "/api/runs"),
        (Method::GET, "/api/robots/emu"),
        (Method::POST, "/api/robots/emu/start"),
        (Method::DELETE, "/api/runs/00000000000000000000000000000000"),
        (Method::GET, "/"),
        (Method::GET, "/healthz"),
        (Method::GET, "/no/such/route"),
    ] {
        let (status, body) = d
            .call_with(method.clone(), uri, &[("host", &evil)], Body::empty())
            .await;
        assert_eq!(
            status,
            StatusCode::MISDIRECTED_REQUEST,
            "{method} {uri}: {body}"
        );
        assert!(
            body["error"].as_str().unwrap().contains("--allowed-host"),
            "{body}"
        );
    }
    let (status, _) = d
        .call_with(
            Method::PUT,
            "/api/robots/emu/mission",
            &[("host", &evil), ("content-type", "application/json")],
            rectangle().to_string(),
        )
        .await;
    assert_eq!(status, StatusCode::MISDIRECTED_REQUEST);
    assert_eq!(
        d.session("emu").status().mission.state,
        MissionStateView::Ready
    );
    for host in [
        format!("localhost:{port}"),
        format!("127.0.0.1:{port}"),
        format!("[::1]:{port}"),
    ] {
        let (status, _) = d
            .call_with(Method::GET, "/healthz", &[("host", &host)], Body::empty())
            .await;
        assert_eq!(status, StatusCode::OK, "{host}");
    }
    // Without a port a Host means port 80 (or 443), not this daemon's.
    let (status, _) = d
        .call_with(
            Method::GET,
            "/healthz",
            &[("host", "localhost")],
            Body::empty(),
        )
        .await;
    assert_eq!(status, StatusCode::MISDIRECTED_REQUEST);
    let (status, body) = d
        .call_with(Method::GET, "/healthz", &[("host", "")], Body::empty())
        .await;
    assert_eq!(status, StatusCode::BAD_REQUEST, "{body}");
    // A second Host is not ignored, whichever comes first.
    let own = format!("127.0.0.1:{port}");
    for hosts in [[own.as_str(), evil.as_str()], [evil.as_str(), own.as_str()]] {
        let (status, body) = d
            .call_with(
                Method::GET,
                "/api/runs",
                &[("host", hosts[0]), ("host", hosts[1])],
                Body::empty(),
            )
            .await;
        assert_eq!(status, StatusCode::BAD_REQUEST, "{hosts:?}: {body}");
        assert!(
            body["error"].as_str().unwrap().contains("2 Host headers"),
            "{body}"
        );
    }
}

#[tokio::test]
async fn allowed_hosts_add_names() {
    let d = TestDaemon::start_with(&[("emu", "emulator:")], None, |s| {
        s.allowed_hosts = vec!["robot.lan".parse().unwrap()];
    })
    .await;
    let host = format!("robot.lan:{}", d.addr.port());
    let (status, _) = d
        .call_with(
            Method::GET,
            "/api/robots",
            &[("host", &host)],
            Body::empty(),
        )
        .await;
    assert_eq!(status, StatusCode::OK);
    let origin = format!("http://{host}");
    let (status, body) = d
        .call_with(
            Method::POST,
            "/api/robots/emu/stop",
            &[("host", &host), ("origin", &origin)],
            Body::empty(),
        )
        .await;
    assert_ne!(status, StatusCode::FORBIDDEN, "{body}");
    assert_ne!(status, StatusCode::MISDIRECTED_REQUEST, "{body}");
}

#[tokio::test]
async fn a_rebound_or_foreign_page_cannot_open_the_telemetry_stream() {
    let d = TestDaemon::emulated().await;
    let addr = d.serve();
    let url = format!("ws://{addr}/api/robots/emu/telemetry");
    let evil = format!("evil.example:{}", addr.port());
    // DNS rebinding: the page's origin and the Host are the attacker's name.
    let mut request = url.as_str().into_client_request().unwrap();
    request.headers_mut().insert("host", evil.parse().unwrap());
    request
        .headers_mut()
        .insert("origin", format!("http://{evil}").parse().unwrap());
    let error = tokio_tungstenite::connect_async(request).await.unwrap_err();
    assert!(error.to_string().contains("421"), "{error}");
    // Another site's page, sent to the right host.
    let mut request = url.as_str().into_client_request().unwrap();
    request
        .headers_mut()
        .insert("sec-fetch-site", "cross-site".parse().unwrap());
    let error = tokio_tungstenite::connect_async(request).await.unwrap_err();
    assert!(error.to_string().contains("403"), "{error}");
}

const TOKEN: &str = "a+b/c= d";

#[tokio::test]
async fn a_query_token_counts_only_on_websocket_upgrades() {
    let d = TestDaemon::start(&[("emu", "emulator:")], Some("s3cret")).await;
    for uri in ["/api/robots?token=s3cret", "/metrics?token=s3cret"] {
        let (status, body) = d.get(uri).await;
        assert_eq!(status, StatusCode::UNAUTHORIZED, "{uri}: {body}");
    }
    let d = TestDaemon::start(&[("emu", "emulator:")], Some(TOKEN)).await;
    let (status, body) = d.get("/api/robots?token=a%2Bb%2Fc%3D%20d").await;
    assert_eq!(status, StatusCode::UNAUTHORIZED, "{body}");
    let (status, _) = d
        .call_with(
            Method::GET,
            "/api/robots",
            &[("authorization", "Bearer a+b/c= d")],
            Body::empty(),
        )
        .await;
    assert_eq!(status, StatusCode::OK);
}

#[tokio::test]
async fn a_token_with_plus_slash_equals_and_space_works_from_a_browser() {
    let d = TestDaemon::start(&[("emu", "emulator:")], Some(TOKEN)).await;
    let addr = d.serve();
    // What `encodeURIComponent` makes of the token.
    let url = format!("ws://{addr}/api/robots/emu/telemetry?token=a%2Bb%2Fc%3D%20d");
    let (mut socket, _) = tokio_tungstenite::connect_async(url).await.unwrap();
    let hello = tokio::time::timeout(std::time::Duration::from_secs(5), socket.next())
        .await
        .expect("hello within 5 s")
        .unwrap()
        .unwrap();
    assert!(hello.to_text().unwrap().contains("\"hello\""), "{hello:?}");
    // `+` is not a space in a query here: percent-decoding only.
    let url = format!("ws://{addr}/api/robots/emu/telemetry?token=a+b/c=+d");
    let error = tokio_tungstenite::connect_async(url).await.unwrap_err();
    assert!(error.to_string().contains("401"), "{error}");
}

//! The HTTP and WebSocket API (axum), documented route by route in `docs/API.md`.

pub mod calibrations;
pub mod error;
pub mod metrics;
pub mod params;
pub mod plan;
pub mod robots;
pub mod runs;
pub mod web;
pub mod ws;

use std::collections::BTreeMap;
use std::sync::Arc;
use std::sync::atomic::AtomicUsize;

use axum::Router;
use axum::extract::{DefaultBodyLimit, Request, State};
use axum::http::{HeaderMap, HeaderName, Method, StatusCode, header};
use axum::middleware::{self, Next};
use axum::response::Response;
use axum::routing::{get, post};

use error::ApiError;

use crate::access::{self, Denied, HostRules};
use crate::calibration::Calibrations;
use crate::session::task::SessionHandle;
use crate::store::Store;

/// The `Sec-Fetch-Site` request header browsers send.
const SEC_FETCH_SITE: HeaderName = HeaderName::from_static("sec-fetch-site");

/// Largest request body accepted, bytes.
pub const BODY_LIMIT: usize = 1024 * 1024;

/// What every handler can reach.
#[derive(Clone)]
pub struct AppState {
    /// The robot sessions, by name.
    pub sessions: Arc<BTreeMap<String, SessionHandle>>,
    /// The data directory.
    pub store: Store,
    /// Bearer token every API request must carry, when set.
    pub token: Option<Arc<str>>,
    /// The names and origins this daemon answers to.
    pub hosts: Arc<HostRules>,
    /// Open WebSocket connections.
    pub ws_clients: Arc<AtomicUsize>,
    /// The telemetry fan-out of each robot with clients.
    pub telemetry: Arc<ws::Hubs>,
    /// Upload and run outcome counters for `/metrics`.
    pub counters: Arc<metrics::Counters>,
    /// What the VDA 5050 gateway reports in `/healthz`.
    pub gateway: Arc<crate::fleet::mqtt::GatewayAlerts>,
    /// The robots' odometry calibrations.
    pub calibrations: Arc<Calibrations>,
}

impl AppState {
    /// State for these sessions; starts the tasks that count their outcomes.
    pub fn new(
        sessions: Vec<SessionHandle>,
        store: Store,
        token: Option<String>,
        hosts: HostRules,
    ) -> Self {
        let counters = Arc::new(metrics::Counters::default());
        for session in &sessions {
            tokio::spawn(metrics::count_outcomes(session.clone(), counters.clone()));
        }
        let sessions: Arc<BTreeMap<_, _>> =
            Arc::new(sessions.into_iter().map(|s| (s.name.clone(), s)).collect());
        Self {
            calibrations: Calibrations::new(store.clone(), sessions.clone()),
            sessions,
            store,
            token: token.map(Arc::from),
            hosts: Arc::new(hosts),
            ws_clients: Arc::new(AtomicUsize::new(0)),
            telemetry: Arc::default(),
            counters,
            gateway: Arc::default(),
        }
    }
}

/// The router with every route, the body limit, the `Host` and `Origin` checks and
/// authentication.
pub fn router(state: AppState) -> Router {
    let api = Router::new()
        .route("/api/robots", get(robots::list))
        .route("/api/robots/{name}", get(robots::get))
        .route(
            "/api/robots/{name}/mission",
            get(robots::get_mission).put(robots::put_mission),
        )
        .route("/api/robots/{name}/start", post(robots::start))
        .route("/api/robots/{name}/stop", post(robots::stop))
        .route("/api/robots/{name}/pause", post(robots::pause))
        .route("/api/robots/{name}/resume", post(robots::resume))
        .route("/api/robots/{name}/pose", post(robots::set_pose))
        .route("/api/robots/{name}/true-pose", get(robots::true_pose))
        .route(
            "/api/robots/{name}/params",
            get(robots::get_params).put(robots::put_params),
        )
        .route("/api/robots/{name}/runs", get(runs::of_robot))
        .route(
            "/api/robots/{name}/calibrations",
            get(calibrations::of_robot).post(calibrations::begin),
        )
        .route("/api/calibrations/{id}", get(calibrations::get))
        .route("/api/calibrations/{id}/run", post(calibrations::run))
        .route(
            "/api/calibrations/{id}/measurement",
            post(calibrations::measure),
        )
        .route("/api/calibrations/{id}/apply", post(calibrations::apply))
        .route("/api/robots/{name}/telemetry", get(ws::telemetry))
        .route("/api/params", get(params::get))
        .route("/api/plan", post(plan::post))
        .route("/api/runs", get(runs::all))
        .route("/api/runs/{id}", get(runs::get).delete(runs::delete))
        .route("/api/runs/{id}/recording.mcap", get(runs::recording))
        .route("/api/runs/{id}/samples", get(runs::samples))
        .route("/metrics", get(metrics::prometheus))
        .route_layer(middleware::from_fn_with_state(state.clone(), guard));
    Router::new()
        .route("/", get(web::index))
        .route("/{*path}", get(web::asset))
        .route("/healthz", get(healthz))
        .merge(api)
        .fallback(not_found)
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(middleware::from_fn_with_state(state.clone(), check_request))
        .with_state(state)
}

/// `GET /healthz`: 200 while the daemon serves, with `status` `ok`, or `degraded` and the
/// `reasons` (a history found damaged at start, finished runs not saved yet, a VDA 5050 vehicle
/// whose broker connection another client took over). Degraded is not 503: a supervisor
/// restarting the daemon would lose the runs it holds in memory.
async fn healthz(State(state): State<AppState>) -> axum::Json<serde_json::Value> {
    let mut reasons = state.store.problems();
    reasons.extend(state.gateway.sentences());
    let status = if reasons.is_empty() { "ok" } else { "degraded" };
    axum::Json(
        serde_json::json!({ "status": status, "robots": state.sessions.len(), "reasons": reasons }),
    )
}

async fn not_found() -> ApiError {
    ApiError::new(StatusCode::NOT_FOUND, "no such route (see docs/API.md)")
}

/// The request's token: `Authorization: Bearer`, or on a WebSocket upgrade (browsers cannot
/// set headers there) `?token=`, percent-decoded.
fn token_of(request: &Request, upgrade: bool) -> Option<String> {
    let bearer = request
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        .map(str::to_string);
    bearer.or_else(|| {
        upgrade
            .then(|| request.uri().query().and_then(access::query_token))
            .flatten()
    })
}

fn is_upgrade(headers: &HeaderMap) -> bool {
    headers
        .get(header::UPGRADE)
        .is_some_and(|v| v.as_bytes().eq_ignore_ascii_case(b"websocket"))
}

fn header_str<'a>(headers: &'a HeaderMap, name: &header::HeaderName) -> Option<&'a str> {
    headers.get(name).and_then(|v| v.to_str().ok())
}

/// Every request: its `Host` must name this daemon; a state-changing one (not GET, HEAD or
/// OPTIONS, or a WebSocket upgrade) must not come from a page of another origin.
async fn check_request(
    State(state): State<AppState>,
    request: Request,
    next: Next,
) -> Result<Response, ApiError> {
    let headers = request.headers();
    state
        .hosts
        .check_hosts(headers.get_all(header::HOST).iter().map(|v| v.as_bytes()))?;
    let safe = matches!(
        *request.method(),
        Method::GET | Method::HEAD | Method::OPTIONS
    );
    if !safe || is_upgrade(headers) {
        state.hosts.check_origin(
            header_str(headers, &header::ORIGIN),
            header_str(headers, &SEC_FETCH_SITE),
        )?;
    }
    Ok(next.run(request).await)
}

/// `/api` and `/metrics`: the bearer token, when one is set.
async fn guard(
    State(state): State<AppState>,
    request: Request,
    next: Next,
) -> Result<Response, ApiError> {
    if let Some(expected) = &state.token {
        let given = token_of(&request, is_upgrade(request.headers()));
        if !given.is_some_and(|given| access::token_matches(expected, &given)) {
            return Err(Denied::Token.into());
        }
    }
    Ok(next.run(request).await)
}

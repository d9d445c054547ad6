//! A client of the Foxglove WebSocket protocol (v1), as Foxglove's app speaks it: connect with
//! the subprotocol, read the advertised channels, subscribe, decode message-data frames.
#![allow(dead_code)]

use std::collections::BTreeMap;
use std::time::Duration;

use futures_util::{SinkExt, StreamExt};
use serde_json::{Value, json};
use tokio_tungstenite::tungstenite::{self, Message, client::IntoClientRequest};

/// A client's socket.
pub type Socket =
    tokio_tungstenite::WebSocketStream<tokio_tungstenite::MaybeTlsStream<tokio::net::TcpStream>>;

/// Connects to `url` offering the `foxglove.sdk.v1` subprotocol.
pub async fn connect(url: &str) -> Result<Socket, tungstenite::Error> {
    connect_offering(url, "foxglove.sdk.v1")
        .await
        .map(|(socket, _)| socket)
}

/// Connects to `url` offering `subprotocols` (comma-separated); answers the socket and the
/// subprotocol the server accepted.
pub async fn connect_offering(
    url: &str,
    subprotocols: &str,
) -> Result<(Socket, String), tungstenite::Error> {
    let mut request = url.into_client_request().unwrap();
    request
        .headers_mut()
        .insert("sec-websocket-protocol", subprotocols.parse().unwrap());
    let (socket, response) = tokio_tungstenite::connect_async(request).await?;
    let accepted = response
        .headers()
        .get("sec-websocket-protocol")
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_string();
    Ok((socket, accepted))
}

/// A channel as advertised: id, schema name, encoding.
#[derive(Debug, Clone)]
pub struct Advertised {
    pub id: u64,
    pub schema_name: String,
    pub encoding: String,
}

/// Reads until the server has advertised `expected` channels; returns them by topic.
pub async fn advertised(socket: &mut Socket, expected: usize) -> BTreeMap<String, Advertised> {
    let mut channels = BTreeMap::new();
    let deadline = tokio::time::Instant::now() + Duration::from_secs(10);
    while channels.len() < expected {
        let message = tokio::time::timeout_at(deadline, socket.next())
            .await
            .unwrap_or_else(|_| panic!("{} of {expected} channels advertised", channels.len()))
            .unwrap()
            .unwrap();
        let Message::Text(text) = message else {
            continue;
        };
        let value: Value = serde_json::from_str(&text).unwrap();
        if value["op"] == "advertise" {
            for channel in value["channels"].as_array().unwrap() {
                channels.insert(
                    channel["topic"].as_str().unwrap().to_string(),
                    Advertised {
                        id: channel["id"].as_u64().unwrap(),
                        schema_name: channel["schemaName"].as_str().unwrap().to_string(),
                        encoding: channel["encoding"].as_str().unwrap().to_string(),
                    },
                );
            }
        }
    }
    channels
}

/// Subscribes to `topics`; the subscription id is the index in `topics`.
pub async fn subscribe(
    socket: &mut Socket,
    channels: &BTreeMap<String, Advertised>,
    topics: &[&str],
) {
    let subscriptions: Vec<Value> = topics
        .iter()
        .enumerate()
        .map(|(i, topic)| json!({ "id": i, "channelId": channels[*topic].id }))
        .collect();
    let message = json!({ "op": "subscribe", "subscriptions": subscriptions });
    socket
        .send(Message::Text(message.to_string().into()))
        .await
        .unwrap();
}

/// A message-data frame: subscription id, log time (ns), JSON payload.
pub fn message_data(bytes: &[u8]) -> Option<(usize, u64, Value)> {
    let (&opcode, rest) = bytes.split_first()?;
    if opcode != 1 || rest.len() < 12 {
        return None;
    }
    let subscription = u32::from_le_bytes(rest[..4].try_into().ok()?) as usize;
    let log_time = u64::from_le_bytes(rest[4..12].try_into().ok()?);
    Some((
        subscription,
        log_time,
        serde_json::from_slice(&rest[12..]).ok()?,
    ))
}

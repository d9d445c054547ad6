//! The telemetry WebSocket's two encodings of the same messages: JSON text messages (the
//! default, what the browser reads) and CBOR binary messages (`?format=cbor`), each a map with
//! the same keys and values.
//!
//! A pose message with `missed` 0 is what every client that keeps up receives: it is encoded
//! once per sample and encoding, by the first client that sends it, and the others send the
//! same bytes ([`SharedPose`]). Only a client that skipped samples gets a message of its own.

use std::sync::OnceLock;

use axum::body::Bytes;
use axum::extract::ws::{Message, Utf8Bytes};
use serde::Serialize;
use serde::ser::SerializeStruct;

use crate::session::task::PoseSample;

/// Names of the encodings, as `?format=` spells them.
pub const FORMATS: [&str; 2] = ["json", "cbor"];

/// The encoding a client asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Format {
    /// JSON text messages.
    #[default]
    Json,
    /// CBOR (RFC 8949) binary messages.
    Cbor,
}

impl Format {
    /// The encoding named `name` (`json` or `cbor`).
    pub fn parse(name: &str) -> Option<Self> {
        match name {
            "json" => Some(Self::Json),
            "cbor" => Some(Self::Cbor),
            _ => None,
        }
    }

    /// `value` as one message of this encoding.
    pub fn message(self, value: &impl Serialize) -> Message {
        match self {
            Self::Json => Message::Text(Utf8Bytes::from(
                serde_json::to_string(value).unwrap_or_default(),
            )),
            Self::Cbor => Message::Binary(Bytes::from(cbor(value))),
        }
    }

    /// The pose message of `sample` for a client that skipped `missed` samples before it: the
    /// shared bytes when it skipped none.
    pub fn pose(self, sample: &PoseSample, missed: u64) -> Message {
        if missed > 0 {
            return self.message(&PoseMessage { sample, missed });
        }
        let fresh = || PoseMessage { sample, missed: 0 };
        match self {
            Self::Json => Message::Text(
                sample
                    .shared
                    .json
                    .get_or_init(|| {
                        Utf8Bytes::from(serde_json::to_string(&fresh()).unwrap_or_default())
                    })
                    .clone(),
            ),
            Self::Cbor => Message::Binary(
                sample
                    .shared
                    .cbor
                    .get_or_init(|| Bytes::from(cbor(&fresh())))
                    .clone(),
            ),
        }
    }
}

/// `value` in CBOR.
fn cbor(value: &impl Serialize) -> Vec<u8> {
    let mut bytes = Vec::with_capacity(256);
    // Writing to a vector fails only if `value` cannot be serialised, which ours always can.
    let _ = ciborium::into_writer(value, &mut bytes);
    bytes
}

/// A sample's pose messages with `missed` 0, each encoded by the first client that sends it
/// and shared by the others.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SharedPose {
    json: OnceLock<Utf8Bytes>,
    cbor: OnceLock<Bytes>,
}

/// A pose message: `type` `pose`, this client's `missed`, then the sample's fields (the order
/// of docs/API.md). A value that is not finite is written as null in both encodings.
struct PoseMessage<'a> {
    sample: &'a PoseSample,
    missed: u64,
}

impl Serialize for PoseMessage<'_> {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        let finite = |value: f64| value.is_finite().then_some(value);
        let PoseSample {
            seq,
            pose,
            received_at_us,
            ..
        } = self.sample;
        let mut map = serializer.serialize_struct("PoseMessage", 14)?;
        map.serialize_field("type", "pose")?;
        map.serialize_field("missed", &self.missed)?;
        map.serialize_field("seq", seq)?;
        map.serialize_field("t_ms", &pose.t_ms)?;
        map.serialize_field("x", &finite(pose.x))?;
        map.serialize_field("y", &finite(pose.y))?;
        map.serialize_field("theta", &finite(pose.theta))?;
        map.serialize_field("v_cmd", &finite(pose.v_cmd))?;
        map.serialize_field("omega_cmd", &finite(pose.omega_cmd))?;
        map.serialize_field("v_meas", &finite(pose.v_meas))?;
        map.serialize_field("omega_meas", &finite(pose.omega_meas))?;
        map.serialize_field("target", &pose.target)?;
        map.serialize_field(
            "cross_track_error_mm",
            &pose.cross_track_error_mm.and_then(finite),
        )?;
        map.serialize_field("received_at_us", received_at_us)?;
        map.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::session::status::PoseView;

    fn sample() -> PoseSample {
        PoseSample {
            seq: 42,
            pose: PoseView {
                t_ms: 1234,
                x: 200.0,
                y: -12.345,
                theta: 1.2345,
                v_cmd: 40.0,
                omega_cmd: -0.25,
                v_meas: 39.871,
                omega_meas: f64::NAN,
                target: 3,
                cross_track_error_mm: Some(0.125),
            },
            received_at_us: 1_700_000_000_123_456,
            shared: SharedPose::default(),
        }
    }

    fn json_of(message: &Message) -> serde_json::Value {
        match message {
            Message::Text(text) => serde_json::from_str(text).unwrap(),
            other => panic!("not a text message: {other:?}"),
        }
    }

    fn cbor_of(message: &Message) -> serde_json::Value {
        match message {
            Message::Binary(bytes) => ciborium::from_reader(&bytes[..]).unwrap(),
            other => panic!("not a binary message: {other:?}"),
        }
    }

    #[test]
    fn the_json_pose_has_every_documented_field_in_order() {
        let Message::Text(text) = Format::Json.pose(&sample(), 7) else {
            panic!("not text");
        };
        assert_eq!(
            text.as_str(),
            "{\"type\":\"pose\",\"missed\":7,\"seq\":42,\"t_ms\":1234,\"x\":200.0,\"y\":-12.345,\
             \"theta\":1.2345,\"v_cmd\":40.0,\"omega_cmd\":-0.25,\"v_meas\":39.871,\
             \"omega_meas\":null,\"target\":3,\"cross_track_error_mm\":0.125,\
             \"received_at_us\":1700000000123456}"
        );
    }

    #[test]
    fn cbor_decodes_to_the_same_fields_as_json() {
        let sample = sample();
        for missed in [0, 7] {
            let json = json_of(&Format::Json.pose(&sample, missed));
            let cbor = cbor_of(&Format::Cbor.pose(&sample, missed));
            assert_eq!(cbor, json, "missed {missed}");
        }
        let event = serde_json::json!({ "type": "lagged", "missed_events": 3 });
        assert_eq!(
            cbor_of(&Format::Cbor.message(&event)),
            json_of(&Format::Json.message(&event))
        );
    }

    #[test]
    fn cbor_is_smaller_than_json() {
        let sample = sample();
        let (Message::Text(json), Message::Binary(cbor)) =
            (Format::Json.pose(&sample, 0), Format::Cbor.pose(&sample, 0))
        else {
            panic!("wrong message kinds");
        };
        assert!(cbor.len() < json.len(), "{} ≥ {}", cbor.len(), json.len());
    }

    #[test]
    fn a_pose_with_nothing_missed_is_encoded_once_and_shared() {
        let sample = sample();
        for format in [Format::Json, Format::Cbor] {
            let first = Format::pose(format, &sample, 0);
            let second = Format::pose(format, &sample, 0);
            let bytes = |m: &Message| match m {
                Message::Text(t) => (t.as_str().as_ptr(), t.len()),
                Message::Binary(b) => (b.as_ptr(), b.len()),
                other => panic!("{other:?}"),
            };
            assert_eq!(bytes(&first), bytes(&second), "{format:?}: the same bytes");
            // A client that skipped samples gets its own message, which says so.
            let own = Format::pose(format, &sample, 5);
            assert_ne!(bytes(&own).0, bytes(&first).0);
            let fields = match format {
                Format::Json => json_of(&own),
                Format::Cbor => cbor_of(&own),
            };
            assert_eq!(fields["missed"], 5);
            let shared = match format {
                Format::Json => json_of(&first),
                Format::Cbor => cbor_of(&first),
            };
            assert_eq!(shared["missed"], 0);
        }
    }

    #[test]
    fn formats_are_parsed_by_name() {
        assert_eq!(Format::parse("json"), Some(Format::Json));
        assert_eq!(Format::parse("cbor"), Some(Format::Cbor));
        assert_eq!(Format::parse("CBOR"), None);
        assert_eq!(Format::parse("postcard"), None);
        assert!(FORMATS.iter().all(|name| Format::parse(name).is_some()));
    }
}

//! Checks VDA 5050 messages against the test schemas in `tests/vda5050/`: the 2.1.0 one written
//! from the specification's field tables (required fields, types, ranges, enumerations; unknown
//! fields refused), and the 2.0.0 one, that schema with what 2.0.0 does otherwise applied as a
//! JSON Patch (RFC 6902: `add`, `remove`, `replace`).

use std::sync::OnceLock;

use serde_json::Value;

/// The protocol versions the schemas check.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Version {
    /// 2.0.0: `messages.schema.json` with `2.0.patch.json` applied.
    V2_0,
    /// 2.1.0: `messages.schema.json`.
    V2_1,
}

impl Version {
    /// As the header's `version` and the daemon's `--vda5050-version` write it.
    pub fn as_str(self) -> &'static str {
        match self {
            Version::V2_0 => "2.0.0",
            Version::V2_1 => "2.1.0",
        }
    }
}

/// The six VDA 5050 message kinds, one per topic.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `connection`.
    Connection,
    /// `factsheet`.
    Factsheet,
    /// `instantActions`.
    InstantActions,
    /// `order`.
    Order,
    /// `state`.
    State,
    /// `visualization`.
    Visualization,
}

impl Kind {
    /// Every kind.
    pub const ALL: [Kind; 6] = [
        Kind::Connection,
        Kind::Factsheet,
        Kind::InstantActions,
        Kind::Order,
        Kind::State,
        Kind::Visualization,
    ];

    /// The topic's last level, which is also the schema's definition name.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Connection => "connection",
            Kind::Factsheet => "factsheet",
            Kind::InstantActions => "instantActions",
            Kind::Order => "order",
            Kind::State => "state",
            Kind::Visualization => "visualization",
        }
    }

    /// The kind of a message published on `topic` (`…/{serialNumber}/{kind}`), if any.
    pub fn of_topic(topic: &str) -> Option<Kind> {
        let last = topic.rsplit('/').next()?;
        Kind::ALL.into_iter().find(|kind| kind.name() == last)
    }
}

/// Applies the JSON Patch `patch` (`add`, `remove`, `replace`; `-` appends to an array).
fn apply_patch(document: &mut Value, patch: &Value) {
    for operation in patch.as_array().expect("a patch is an array") {
        let op = operation["op"].as_str().expect("an op");
        let path = operation["path"].as_str().expect("a path");
        let (parent, key) = path.rsplit_once('/').expect("a path below the root");
        let key = key.replace("~1", "/").replace("~0", "~");
        let target = document
            .pointer_mut(parent)
            .unwrap_or_else(|| panic!("the patch's path {parent} is not in the schema"));
        let value = || operation["value"].clone();
        match (op, target) {
            ("remove", Value::Object(map)) => {
                map.remove(&key)
                    .unwrap_or_else(|| panic!("the patch removes {path}, which is not there"));
            }
            ("add" | "replace", Value::Object(map)) => {
                let old = map.insert(key, value());
                assert!(
                    op == "add" || old.is_some(),
                    "the patch replaces {path}, which is not there"
                );
            }
            ("add", Value::Array(items)) if key == "-" => items.push(value()),
            (op, _) => panic!("the patch's `{op}` at {path} is not supported"),
        }
    }
}

/// The definitions of `version`'s schema.
fn definitions(version: Version) -> Value {
    let mut definitions: Value =
        serde_json::from_str(include_str!("../vda5050/messages.schema.json"))
            .expect("the schema file is JSON");
    if version == Version::V2_0 {
        let patch: Value = serde_json::from_str(include_str!("../vda5050/2.0.patch.json"))
            .expect("the patch file is JSON");
        apply_patch(&mut definitions, &patch);
    }
    definitions
}

fn compile(version: Version) -> [jsonschema::Validator; 6] {
    let definitions = definitions(version);
    Kind::ALL.map(|kind| {
        let mut schema = definitions.clone();
        schema["$ref"] = Value::String(format!("#/$defs/{}", kind.name()));
        jsonschema::options()
            .with_draft(jsonschema::Draft::Draft202012)
            .should_validate_formats(true)
            .build(&schema)
            .unwrap_or_else(|e| panic!("the {} schema does not compile: {e}", kind.name()))
    })
}

fn validators(version: Version) -> &'static [jsonschema::Validator; 6] {
    static V2_0: OnceLock<[jsonschema::Validator; 6]> = OnceLock::new();
    static V2_1: OnceLock<[jsonschema::Validator; 6]> = OnceLock::new();
    match version {
        Version::V2_0 => V2_0.get_or_init(|| compile(version)),
        Version::V2_1 => V2_1.get_or_init(|| compile(version)),
    }
}

/// Checks `message` against `version`'s schema of `kind`; the error lists every violation with
/// the JSON path where it is.
pub fn validate_in(version: Version, kind: Kind, message: &Value) -> Result<(), String> {
    let index = Kind::ALL.iter().position(|k| *k == kind).expect("a kind");
    let errors: Vec<String> = validators(version)[index]
        .iter_errors(message)
        .map(|error| format!("at `{}`: {error}", error.instance_path()))
        .collect();
    if errors.is_empty() {
        Ok(())
    } else {
        Err(format!(
            "{} message does not conform to VDA 5050 {}: {}",
            kind.name(),
            version.as_str(),
            errors.join("; ")
        ))
    }
}

/// Checks `message` against the 2.1.0 schema of `kind`.
pub fn validate(kind: Kind, message: &Value) -> Result<(), String> {
    validate_in(Version::V2_1, kind, message)
}

/// Checks a message captured on `topic` against `version`'s schemas: its kind from the topic,
/// its payload as JSON.
pub fn validate_published(version: Version, topic: &str, payload: &[u8]) -> Result<(), String> {
    let kind = Kind::of_topic(topic).ok_or_else(|| format!("`{topic}` is not a VDA 5050 topic"))?;
    let message: Value = serde_json::from_slice(payload)
        .map_err(|e| format!("the payload on `{topic}` is not JSON: {e}"))?;
    validate_in(version, kind, &message).map_err(|e| format!("{topic}: {e}"))
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    fn header(id: u32) -> Value {
        json!({
            "headerId": id,
            "timestamp": "2026-12-15T10:40:03.12Z",
            "version": "2.1.0",
            "manufacturer": "waylink",
            "serialNumber": "epuck-1"
        })
    }

    fn with_header(id: u32, body: Value) -> Value {
        let mut message = header(id);
        message
            .as_object_mut()
            .unwrap()
            .extend(body.as_object().unwrap().clone());
        message
    }

    fn order() -> Value {
        with_header(
            1,
            json!({
                "orderId": "order-1",
                "orderUpdateId": 0,
                "nodes": [
                    {"nodeId": "n1", "sequenceId": 0, "released": true, "actions": [],
                     "nodePosition": {"x": 0.2, "y": 0.2, "mapId": "arena"}},
                    {"nodeId": "n2", "sequenceId": 2, "released": true, "actions": [],
                     "nodePosition": {"x": 0.6, "y": 0.2, "theta": 0.0, "allowedDeviationXY": 0.03, "mapId": "arena"}}
                ],
                "edges": [
                    {"edgeId": "e1", "sequenceId": 1, "released": true, "startNodeId": "n1",
                     "endNodeId": "n2", "actions": [], "maxSpeed": 0.04}
                ]
            }),
        )
    }

    fn state() -> Value {
        with_header(
            7,
            json!({
                "orderId": "order-1",
                "orderUpdateId": 0,
                "lastNodeId": "n1",
                "lastNodeSequenceId": 0,
                "nodeStates": [{"nodeId": "n2", "sequenceId": 2, "released": true}],
                "edgeStates": [{"edgeId": "e1", "sequenceId": 1, "released": true}],
                "agvPosition": {"positionInitialized": true, "x": 0.3, "y": 0.2, "theta": 0.01, "mapId": "arena"},
                "velocity": {"vx": 0.04, "vy": 0.0, "omega": 0.0},
                "driving": true,
                "paused": false,
                "actionStates": [{"actionId": "a1", "actionType": "startPause", "actionStatus": "FINISHED"}],
                "batteryState": {"batteryCharge": 0.0, "charging": false},
                "operatingMode": "AUTOMATIC",
                "errors": [{"errorType": "linkLost", "errorLevel": "FATAL",
                            "errorReferences": [{"referenceKey": "orderId", "referenceValue": "order-1"}]}],
                "information": [{"infoType": "battery", "infoLevel": "INFO", "infoDescription": "not reported"}],
                "safetyState": {"eStop": "NONE", "fieldViolation": false}
            }),
        )
    }

    fn factsheet() -> Value {
        with_header(
            0,
            json!({
                "typeSpecification": {"seriesName": "e-puck", "agvKinematic": "DIFF", "agvClass": "CARRIER",
                    "maxLoadMass": 0.0, "localizationTypes": [], "navigationTypes": ["AUTONOMOUS"]},
                "physicalParameters": {"speedMin": 0.0, "speedMax": 0.13, "accelerationMax": 0.5,
                    "decelerationMax": 0.5, "heightMin": 0.05, "heightMax": 0.05, "width": 0.07, "length": 0.07},
                "protocolLimits": {"maxStringLens": {"msgLen": 262144, "idLen": 64},
                    "maxArrayLens": {"order.nodes": 256, "instantActions": 16},
                    "timing": {"minOrderInterval": 0.0, "minStateInterval": 0.1, "visualizationInterval": 0.1}},
                "protocolFeatures": {"optionalParameters": [{"parameter": "order.nodes.nodePosition.allowedDeviationXY", "support": "SUPPORTED"}],
                    "agvActions": [{"actionType": "cancelOrder", "actionScopes": ["INSTANT"], "blockingTypes": ["HARD"]}]},
                "agvGeometry": {},
                "loadSpecification": {}
            }),
        )
    }

    #[test]
    fn messages_shaped_like_the_specifications_examples_conform() {
        validate(Kind::Order, &order()).unwrap();
        validate(Kind::State, &state()).unwrap();
        validate(Kind::Factsheet, &factsheet()).unwrap();
        validate(
            Kind::InstantActions,
            &with_header(3, json!({"actions": [{"actionType": "cancelOrder", "actionId": "c1", "blockingType": "HARD"}]})),
        )
        .unwrap();
        validate(
            Kind::Connection,
            &with_header(0, json!({"connectionState": "CONNECTIONBROKEN"})),
        )
        .unwrap();
        validate(
            Kind::Visualization,
            &with_header(9, json!({"agvPosition": {"positionInitialized": false, "x": 0.0, "y": 0.0, "theta": 0.0, "mapId": "arena"}})),
        )
        .unwrap();
    }

    fn refusal(kind: Kind, message: &Value) -> String {
        validate(kind, message).expect_err("the message should not conform")
    }

    #[test]
    fn a_missing_required_field_is_named_with_its_path() {
        let mut message = state();
        message["safetyState"]
            .as_object_mut()
            .unwrap()
            .remove("fieldViolation");
        let error = refusal(Kind::State, &message);
        assert!(
            error.contains("/safetyState") && error.contains("fieldViolation"),
            "{error}"
        );
        let mut message = order();
        message.as_object_mut().unwrap().remove("headerId");
        assert!(refusal(Kind::Order, &message).contains("headerId"));
    }

    #[test]
    fn unknown_fields_wrong_enumerations_and_ranges_are_refused() {
        let mut message = state();
        message["lastNodeID"] = json!("n1");
        assert!(refusal(Kind::State, &message).contains("lastNodeID"));
        let mut message = state();
        message["actionStates"][0]["actionStatus"] = json!("PAUSED");
        assert!(refusal(Kind::State, &message).contains("/actionStates/0/actionStatus"));
        let mut message = state();
        message["agvPosition"]["theta"] = json!(3.5);
        assert!(refusal(Kind::State, &message).contains("/agvPosition/theta"));
        let mut message = state();
        message["nodeStates"][0]["sequenceId"] = json!(-1);
        assert!(refusal(Kind::State, &message).contains("/nodeStates/0/sequenceId"));
        let mut message = order();
        message["nodes"][1]["actions"] =
            json!([{"actionType": "pick", "actionId": "p", "blockingType": "SOMETIMES"}]);
        assert!(refusal(Kind::Order, &message).contains("/nodes/1/actions/0/blockingType"));
    }

    #[test]
    fn header_fields_follow_the_protocol_header_rules() {
        for (field, value) in [
            ("timestamp", json!("2026-12-15 10:40:03")),
            ("timestamp", json!("2026-12-15T10:40:03+01:00")),
            ("version", json!("1.1.0")),
            ("headerId", json!(4_294_967_296_u64)),
            ("serialNumber", json!("robot/1")),
        ] {
            let mut message = with_header(0, json!({"connectionState": "ONLINE"}));
            message[field] = value.clone();
            let error = refusal(Kind::Connection, &message);
            assert!(error.contains(field), "{field} = {value}: {error}");
        }
    }

    #[test]
    fn a_captured_message_is_checked_by_its_topic() {
        let payload = with_header(0, json!({"connectionState": "ONLINE"})).to_string();
        validate_published(
            Version::V2_1,
            "uagv/v2/waylink/epuck-1/connection",
            payload.as_bytes(),
        )
        .unwrap();
        let error = validate_published(
            Version::V2_1,
            "uagv/v2/waylink/epuck-1/state",
            payload.as_bytes(),
        )
        .expect_err("a connection message is not a state");
        assert!(
            error.starts_with("uagv/v2/waylink/epuck-1/state"),
            "{error}"
        );
        assert!(
            validate_published(Version::V2_1, "uagv/v2/waylink/epuck-1/status", b"{}").is_err()
        );
        assert!(
            validate_published(Version::V2_1, "uagv/v2/waylink/epuck-1/state", b"{")
                .unwrap_err()
                .contains("not JSON")
        );
    }

    #[test]
    fn the_2_0_schema_takes_2_0_headers_and_refuses_what_2_1_added() {
        let mut connection = with_header(0, json!({"connectionState": "ONLINE"}));
        assert!(validate_in(Version::V2_0, Kind::Connection, &connection).is_err());
        connection["version"] = json!("2.0.0");
        validate_in(Version::V2_0, Kind::Connection, &connection).unwrap();
        assert!(validate(Kind::Connection, &connection).is_err());
        let mut state = state();
        state["version"] = json!("2.0.0");
        validate_in(Version::V2_0, Kind::State, &state).unwrap();
        state["errors"] =
            json!([{"errorType": "orderError", "errorLevel": "WARNING", "errorHint": "x"}]);
        let error = validate_in(Version::V2_0, Kind::State, &state).unwrap_err();
        assert!(error.contains("errorHint"), "{error}");
        state["errors"] = json!([]);
        state["nodeStates"] = json!([{"nodeId": "n1", "sequenceId": 2, "released": true,
            "nodePosition": {"x": 1.0, "y": 2.0, "mapId": "arena"}}]);
        let error = validate_in(Version::V2_0, Kind::State, &state).unwrap_err();
        assert!(error.contains("theta"), "{error}");
        let mut sheet = factsheet();
        sheet["version"] = json!("2.0.0");
        // An action's blocking types came with 2.1.
        let error = validate_in(Version::V2_0, Kind::Factsheet, &sheet).unwrap_err();
        assert!(error.contains("blockingTypes"), "{error}");
        sheet["protocolFeatures"]["agvActions"][0]
            .as_object_mut()
            .unwrap()
            .remove("blockingTypes");
        validate_in(Version::V2_0, Kind::Factsheet, &sheet).unwrap();
        sheet["vehicleConfig"] = json!({"versions": []});
        let error = validate_in(Version::V2_0, Kind::Factsheet, &sheet).unwrap_err();
        assert!(error.contains("vehicleConfig"), "{error}");
    }
}

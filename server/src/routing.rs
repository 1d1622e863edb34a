//! The routing-key header (`dsas-routing-key`, [`dsas_proto::ROUTING_KEY_HEADER`]): read from a call's
//! metadata and checked against what the call is about. A call without it is served as before.

use dsas_control::Problem;
use dsas_gain_store::GainSetId;
use dsas_proto::{routing_key, v1 as pb, PEER_FETCH_HEADER, ROUTING_KEY_HEADER};
use tonic::metadata::{Ascii, MetadataMap, MetadataValue};

use crate::error::ServiceError;

/// The routing key of a call, when it carries one; a malformed one is `INVALID_ARGUMENT` naming the
/// header.
pub fn key_of(md: &MetadataMap) -> Result<Option<GainSetId>, ServiceError> {
    let Some(v) = md.get(ROUTING_KEY_HEADER) else {
        return Ok(None);
    };
    let text = v.to_str().map_err(|_| {
        ServiceError::bad_request(ROUTING_KEY_HEADER, "not ASCII (64 hex digits expected)")
    })?;
    GainSetId::parse_hex(text.trim())
        .map(Some)
        .map_err(|e| ServiceError::bad_request(ROUTING_KEY_HEADER, e.to_string()))
}

/// Whether the call is a peer's fetch (`dsas-peer-fetch: 1`): answered from the store only.
pub fn is_peer_fetch(md: &MetadataMap) -> bool {
    md.get(PEER_FETCH_HEADER).is_some_and(|v| v == "1")
}

/// A present `key` must be the routing key of `problem` (whose gain set is `id`) or `id` itself.
pub fn check(key: Option<GainSetId>, problem: &Problem, id: GainSetId) -> Result<(), ServiceError> {
    let Some(key) = key else { return Ok(()) };
    let expected = routing_key(problem);
    if key == expected || key == id {
        return Ok(());
    }
    Err(ServiceError::bad_request(
        ROUTING_KEY_HEADER,
        format!(
            "{} is not this call's routing key {} (the id of its Theorem 1 problem; gain set {})",
            key.to_hex(),
            expected.to_hex(),
            id.to_hex()
        ),
    ))
}

/// The `dsas-routing-key` header value of gain set `g` (None when it carries no decodable problem), for
/// the responses of Synthesize and GetGainSet ([`with_key`]), so that a client that does not derive keys
/// itself (the Python package) can send it on the gain set's later calls.
pub fn key_header(g: &pb::GainSet) -> Option<MetadataValue<Ascii>> {
    let p = Problem::try_from(g.problem.as_ref()?).ok()?;
    MetadataValue::try_from(routing_key(&p).to_hex()).ok()
}

/// `msg` as a response, with the routing-key header `key` when there is one.
pub fn with_key<T>(msg: T, key: Option<MetadataValue<Ascii>>) -> tonic::Response<T> {
    let mut response = tonic::Response::new(msg);
    if let Some(v) = key {
        response.metadata_mut().insert(ROUTING_KEY_HEADER, v);
    }
    response
}

#[cfg(test)]
mod tests {
    use super::*;
    use dsas_proto::gain_set_id;

    #[test]
    fn a_present_key_must_be_the_problems_and_a_missing_one_passes() {
        let mut p = Problem::default();
        p.driver.sigma_1 = 2.5;
        let id = gain_set_id(&p);
        let key = routing_key(&p);
        assert_ne!(id, key);
        assert!(check(None, &p, id).is_ok());
        assert!(check(Some(key), &p, id).is_ok());
        assert!(check(Some(id), &p, id).is_ok());
        let other = GainSetId::derive("x", b"y");
        let e = check(Some(other), &p, id).unwrap_err();
        let s = tonic::Status::from(e);
        assert_eq!(s.code(), tonic::Code::InvalidArgument);
        assert!(
            s.message().starts_with("dsas-routing-key: "),
            "{}",
            s.message()
        );
        assert!(s.message().contains(&key.to_hex()), "{}", s.message());
        assert_eq!(s.metadata().get("dsas-field").unwrap(), ROUTING_KEY_HEADER);
    }

    #[test]
    fn a_response_carries_the_key_of_its_gain_set() {
        let mut p = Problem::default();
        p.driver.sigma_1 = 2.5;
        let g = pb::GainSet {
            problem: Some((&p).into()),
            ..Default::default()
        };
        let r = with_key((), key_header(&g));
        let sent = key_of(r.metadata()).unwrap();
        assert_eq!(sent, Some(routing_key(&p)));
        assert_ne!(sent, Some(dsas_proto::gain_set_id(&p)));
        let r = with_key((), key_header(&pb::GainSet::default()));
        assert!(r.metadata().get(ROUTING_KEY_HEADER).is_none());
    }

    #[test]
    fn the_header_is_parsed_and_a_bad_one_is_named() {
        let mut md = MetadataMap::new();
        assert_eq!(key_of(&md).unwrap(), None);
        let id = GainSetId::derive("x", b"y");
        md.insert(ROUTING_KEY_HEADER, id.to_hex().parse().unwrap());
        assert_eq!(key_of(&md).unwrap(), Some(id));
        md.insert(ROUTING_KEY_HEADER, "abc".parse().unwrap());
        let e = key_of(&md).unwrap_err();
        assert!(e.to_string().starts_with("dsas-routing-key: "), "{e}");
        assert!(!is_peer_fetch(&md));
        md.insert(PEER_FETCH_HEADER, "1".parse().unwrap());
        assert!(is_peer_fetch(&md));
    }
}

//! Optional bearer-token authentication (every service but grpc.health.v1 is wrapped with it).

use std::sync::Arc;

use tonic::service::Interceptor;
use tonic::{Request, Status};

use crate::error::ServiceError;

/// Checks `authorization: Bearer TOKEN` when a token is configured; passes everything otherwise.
#[derive(Clone, Default)]
pub struct BearerAuth {
    token: Option<Arc<[u8]>>,
}

impl std::fmt::Debug for BearerAuth {
    /// Whether a token is set, never the token.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("BearerAuth")
            .field("token", &self.token.as_ref().map(|_| "<set>"))
            .finish()
    }
}

impl BearerAuth {
    pub fn new(token: Option<&str>) -> Self {
        Self {
            token: token.map(|t| Arc::from(t.as_bytes())),
        }
    }
}

/// Compare without an early exit on the first differing byte.
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

impl Interceptor for BearerAuth {
    fn call(&mut self, req: Request<()>) -> Result<Request<()>, Status> {
        let Some(expected) = &self.token else {
            return Ok(req);
        };
        let given = req
            .metadata()
            .get("authorization")
            .and_then(|v| v.to_str().ok())
            .and_then(|v| {
                v.strip_prefix("Bearer ")
                    .or_else(|| v.strip_prefix("bearer "))
            });
        match given {
            Some(t) if constant_time_eq(t.trim().as_bytes(), expected) => Ok(req),
            Some(_) => Err(ServiceError::Unauthenticated("invalid bearer token".into()).into()),
            None => Err(ServiceError::Unauthenticated(
                "missing `authorization: Bearer <token>` metadata".into(),
            )
            .into()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn with(h: Option<&str>) -> Request<()> {
        let mut r = Request::new(());
        if let Some(h) = h {
            r.metadata_mut().insert("authorization", h.parse().unwrap());
        }
        r
    }

    #[test]
    fn token_is_checked_only_when_set() {
        let mut open = BearerAuth::new(None);
        assert!(open.call(with(None)).is_ok());
        let mut auth = BearerAuth::new(Some("s3cret"));
        assert!(auth.call(with(Some("Bearer s3cret"))).is_ok());
        let e = auth.call(with(Some("Bearer nope"))).unwrap_err();
        assert_eq!(e.code(), tonic::Code::Unauthenticated);
        assert!(auth.call(with(None)).is_err());
        assert!(auth.call(with(Some("s3cret"))).is_err());
    }
}

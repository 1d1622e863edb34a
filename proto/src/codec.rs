//! The codec of the `SharedControl` service: prost's encoding and decoding, and after a message is
//! encoded its buffers are handed back ([`Wire::recycle`]) instead of dropped; a message that does not
//! decode is named by its side ([`Wire::MALFORMED`]).
//!
//! tonic takes each answer of a stream by value, encodes it and drops it. For `StepBatch` that is a
//! vector of a thousand answers, each with its own `memberships` (and, on a fault, strings): a thousand
//! allocations and frees a message. With this codec the encoder hands the answer's `results` to a small
//! pool ([`batch_results`]), from which the next answer of any `StepBatch` stream is written over
//! (`Batch::answer` reuses the elements and their memberships): no allocation per vehicle
//! once the pool holds a vector of the batch's size. Every other message is encoded and dropped as by
//! `tonic_prost::ProstCodec`.
//!
//! Decoding is prost's too, but a message that does not decode is not tonic_prost's `INTERNAL`: a
//! request the server cannot decode is the caller's bad input, `INVALID_ARGUMENT` with prost's account
//! of it (which names the message and the field, e.g. `StepRequest.t: invalid wire type`); an answer the
//! client cannot decode stays `INTERNAL`.
//!
//! The pool is bounded: at most [`POOL_MAX`] vectors, each of at most [`POOL_MAX_LEN`] answers (a
//! larger one is dropped), so it keeps at most about 16 MB (8 x 8 192 answers of about 250 bytes)
//! whatever the streams did.

use std::marker::PhantomData;
use std::sync::Mutex;

use prost::Message;
use tonic::codec::{BufferSettings, Codec, DecodeBuf, Decoder, EncodeBuf, Encoder};
use tonic::{Code, Status};

use crate::v1 as pb;

/// A message of the service as the codec handles it: what becomes of it once encoded (dropped by
/// default, or its buffers kept for reuse) and the status of bytes that do not decode as it.
pub trait Wire: Sized {
    /// A request (decoded by the server): `INVALID_ARGUMENT`, the caller's input; an answer (decoded
    /// by the client): `INTERNAL`.
    const MALFORMED: Code;

    /// Called with the message just encoded.
    fn recycle(self) {}
}

macro_rules! wire {
    ($code:expr => $($t:ty),*) => { $(impl Wire for $t { const MALFORMED: Code = $code; })* };
}
wire!(Code::InvalidArgument => pb::SynthesizeRequest, pb::GetGainSetRequest,
    pb::ListGainSetsRequest, pb::StepRequest, pb::StepBatchRequest);
wire!(Code::Internal => pb::SynthesizeResponse, pb::GainSet, pb::ListGainSetsResponse,
    pb::StepResponse);

/// The answers of an encoded `StepBatchResponse` go to the pool.
impl Wire for pb::StepBatchResponse {
    const MALFORMED: Code = Code::Internal;

    fn recycle(self) {
        let results = self.results;
        if results.capacity() == 0 || results.capacity() > POOL_MAX_LEN {
            return;
        }
        let mut pool = POOL
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        if pool.len() < POOL_MAX {
            pool.push(results);
        }
    }
}

/// Most vectors the pool keeps.
pub const POOL_MAX: usize = 8;
/// Largest vector (in answers) the pool keeps.
pub const POOL_MAX_LEN: usize = 8192;

static POOL: Mutex<Vec<Vec<pb::VehicleStepResponse>>> = Mutex::new(Vec::new());

/// A vector to write a `StepBatchResponse`'s answers over: one handed back by the encoder (its
/// elements kept, to be overwritten), or a new one.
pub fn batch_results() -> Vec<pb::VehicleStepResponse> {
    POOL.lock()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .pop()
        .unwrap_or_default()
}

/// prost's codec, with [`Wire::recycle`] after encoding (the `codec_path` of the generated service).
#[derive(Debug, Clone)]
pub struct RecyclingCodec<T, U>(PhantomData<(T, U)>);

impl<T, U> Default for RecyclingCodec<T, U> {
    fn default() -> Self {
        Self(PhantomData)
    }
}

impl<T, U> Codec for RecyclingCodec<T, U>
where
    T: Message + Wire + Send + 'static,
    U: Message + Default + Wire + Send + 'static,
{
    type Encode = T;
    type Decode = U;
    type Encoder = RecyclingEncoder<T>;
    type Decoder = NamingDecoder<U>;

    fn encoder(&mut self) -> Self::Encoder {
        RecyclingEncoder(PhantomData)
    }

    fn decoder(&mut self) -> Self::Decoder {
        NamingDecoder(PhantomData)
    }
}

/// Decodes as prost does; a message that does not decode is [`Wire::MALFORMED`] with prost's account.
#[derive(Debug, Clone)]
pub struct NamingDecoder<U>(PhantomData<U>);

impl<U: Message + Default + Wire> Decoder for NamingDecoder<U> {
    type Item = U;
    type Error = Status;

    fn decode(&mut self, buf: &mut DecodeBuf<'_>) -> Result<Option<U>, Status> {
        U::decode(buf)
            .map(Some)
            .map_err(|e| malformed(U::MALFORMED, &e))
    }

    fn buffer_settings(&self) -> BufferSettings {
        BufferSettings::default()
    }
}

fn malformed(code: Code, e: &prost::DecodeError) -> Status {
    Status::new(code, format!("malformed message: {e}"))
}

/// Encodes as prost does, then [`Wire::recycle`]s the message.
#[derive(Debug, Clone)]
pub struct RecyclingEncoder<T>(PhantomData<T>);

impl<T: Message + Wire> Encoder for RecyclingEncoder<T> {
    type Item = T;
    type Error = Status;

    fn encode(&mut self, item: T, buf: &mut EncodeBuf<'_>) -> Result<(), Status> {
        // tonic reserves the buffer for the message: encoding cannot run out of space.
        item.encode(buf)
            .map_err(|e| Status::internal(format!("encoding a message: {e}")))?;
        item.recycle();
        Ok(())
    }

    fn buffer_settings(&self) -> BufferSettings {
        BufferSettings::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_request_that_does_not_decode_is_invalid_argument_naming_the_field() {
        // Field 3 (t, a double) sent as a length-delimited string.
        let bytes = [0x1a, 0x01, 0x00];
        let e = pb::StepRequest::decode(&bytes[..]).unwrap_err();
        let s = malformed(<pb::StepRequest as Wire>::MALFORMED, &e);
        assert_eq!(s.code(), Code::InvalidArgument);
        assert!(s.message().contains("StepRequest.t"), "{}", s.message());
        assert_eq!(<pb::StepResponse as Wire>::MALFORMED, Code::Internal);
    }

    fn answer(n: usize) -> pb::StepBatchResponse {
        pb::StepBatchResponse {
            results: (0..n)
                .map(|k| pb::VehicleStepResponse {
                    vehicle: k as u32,
                    step: Some(pb::StepResponse {
                        memberships: vec![0.125; 8],
                        ..Default::default()
                    }),
                })
                .collect(),
        }
    }

    // One test: the pool is global, and other tests of this binary do not touch it.
    #[test]
    fn an_encoded_batch_answer_comes_back_with_its_buffers_and_the_pool_is_bounded() {
        POOL.lock().unwrap().clear();
        answer(1000).recycle();
        let back = batch_results();
        assert_eq!(back.len(), 1000, "the elements are kept, to be overwritten");
        assert!(back
            .iter()
            .all(|r| r.step.as_ref().unwrap().memberships.capacity() >= 8));
        assert!(
            batch_results().is_empty(),
            "the pool gave its one vector away"
        );

        // Bounded: at most POOL_MAX vectors, none longer than POOL_MAX_LEN.
        answer(POOL_MAX_LEN + 1).recycle();
        assert_eq!(POOL.lock().unwrap().len(), 0);
        for _ in 0..POOL_MAX + 3 {
            answer(2).recycle();
        }
        assert_eq!(POOL.lock().unwrap().len(), POOL_MAX);
        // Other messages are dropped as before.
        pb::StepResponse::default().recycle();
        assert_eq!(POOL.lock().unwrap().len(), POOL_MAX);
    }
}

//! Access tokens: signed, expiring grants of one model (or all), checked at Hello before any
//! model data leaves. A token is `cas1.PAYLOAD.TAG`: PAYLOAD is the base64url (unpadded) JSON
//! `{"model":NAME,"exp":UNIX_SECONDS}` (`"*"` grants every model), TAG the HMAC-SHA256 of
//! `cas1.PAYLOAD` under the server's key. The key is a file of at least 32 secret bytes; the
//! server that verifies and the `cas-server token` that mints share it. Tokens travel in Hello
//! only, never in a URL.

use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use base64::Engine;
use base64::engine::general_purpose::URL_SAFE_NO_PAD;
use ring::hmac;
use serde::{Deserialize, Serialize};
use thiserror::Error;

const PREFIX: &str = "cas1";
/// Fewer key bytes than this are refused: HMAC-SHA256 wants a key as long as its output.
pub const MIN_KEY_BYTES: usize = 32;
/// Longer tokens are refused unread (a model name is at most a file stem).
pub const MAX_TOKEN_BYTES: usize = 1024;
/// The longest lifetime `cas-server token` mints.
pub const MAX_TTL: Duration = Duration::from_secs(366 * 24 * 3600);
/// The model name that grants every model.
pub const ANY_MODEL: &str = "*";

/// Why a key file cannot be used.
#[derive(Debug, Error)]
pub enum KeyError {
    #[error("{path}: {reason}")]
    Read { path: PathBuf, reason: String },
    #[error(
        "{path}: {len} bytes; a token key needs at least {MIN_KEY_BYTES} secret bytes (e.g. head -c 32 /dev/urandom > {path})"
    )]
    TooShort { path: PathBuf, len: usize },
}

/// Why a token was refused. The texts are what the client is told.
#[derive(Debug, Error, PartialEq, Eq)]
pub enum TokenError {
    #[error(
        "this server needs an access token (cas-desktop --token, or #token= in the page's address)"
    )]
    Missing,
    #[error("the access token is not one this server issued")]
    NotIssuedHere,
    #[error("the access token expired {ago_s} s ago")]
    Expired { ago_s: u64 },
    #[error("the access token grants {granted:?}, not {asked:?}")]
    OtherModel { granted: String, asked: String },
}

/// What a token's payload says.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
struct Claims {
    model: String,
    exp: u64,
}

/// A verified token: which models the session may open, and until when.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Grant {
    model: String,
    pub expires_unix_s: u64,
}

impl Grant {
    pub fn allows(&self, model: &str) -> bool {
        self.model == ANY_MODEL || self.model == model
    }

    /// The model an open may name, or why not (also once the token has expired).
    pub fn check(&self, model: &str, now: SystemTime) -> Result<(), TokenError> {
        expired(self.expires_unix_s, now)?;
        match self.allows(model) {
            true => Ok(()),
            false => Err(TokenError::OtherModel {
                granted: self.model.clone(),
                asked: model.to_owned(),
            }),
        }
    }
}

/// The shared secret tokens are signed with.
pub struct TokenKey(hmac::Key);

impl std::fmt::Debug for TokenKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("TokenKey(..)")
    }
}

impl TokenKey {
    pub fn from_bytes(secret: &[u8]) -> Option<Self> {
        (secret.len() >= MIN_KEY_BYTES).then(|| Self(hmac::Key::new(hmac::HMAC_SHA256, secret)))
    }

    pub fn load(path: &Path) -> Result<Self, KeyError> {
        let secret = std::fs::read(path).map_err(|e| KeyError::Read {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Self::from_bytes(&secret).ok_or(KeyError::TooShort {
            path: path.to_path_buf(),
            len: secret.len(),
        })
    }

    /// A token granting `model` (or [`ANY_MODEL`]) until `expires`.
    pub fn mint(&self, model: &str, expires: SystemTime) -> String {
        let claims = Claims {
            model: model.to_owned(),
            exp: unix_s(expires),
        };
        // Serialising two plain fields cannot fail.
        let json = serde_json::to_vec(&claims).unwrap_or_default();
        let signed = format!("{PREFIX}.{}", URL_SAFE_NO_PAD.encode(json));
        let tag = hmac::sign(&self.0, signed.as_bytes());
        format!("{signed}.{}", URL_SAFE_NO_PAD.encode(tag.as_ref()))
    }

    /// Checks the signature first (so nothing of a forged token is believed), then expiry.
    pub fn verify(&self, token: Option<&str>, now: SystemTime) -> Result<Grant, TokenError> {
        let token = token.ok_or(TokenError::Missing)?.trim();
        if token.len() > MAX_TOKEN_BYTES {
            return Err(TokenError::NotIssuedHere);
        }
        let (signed, tag) = token.rsplit_once('.').ok_or(TokenError::NotIssuedHere)?;
        let tag = URL_SAFE_NO_PAD
            .decode(tag)
            .map_err(|_| TokenError::NotIssuedHere)?;
        hmac::verify(&self.0, signed.as_bytes(), &tag).map_err(|_| TokenError::NotIssuedHere)?;
        let payload = signed
            .strip_prefix(PREFIX)
            .and_then(|rest| rest.strip_prefix('.'))
            .ok_or(TokenError::NotIssuedHere)?;
        let claims: Claims = URL_SAFE_NO_PAD
            .decode(payload)
            .ok()
            .and_then(|json| serde_json::from_slice(&json).ok())
            .ok_or(TokenError::NotIssuedHere)?;
        expired(claims.exp, now)?;
        Ok(Grant {
            model: claims.model,
            expires_unix_s: claims.exp,
        })
    }
}

fn unix_s(t: SystemTime) -> u64 {
    t.duration_since(UNIX_EPOCH).map_or(0, |d| d.as_secs())
}

fn expired(exp: u64, now: SystemTime) -> Result<(), TokenError> {
    let now = unix_s(now);
    match now >= exp {
        true => Err(TokenError::Expired { ago_s: now - exp }),
        false => Ok(()),
    }
}

/// `90s`, `15m`, `12h`, `7d` (or plain seconds), at most [`MAX_TTL`].
pub fn parse_ttl(text: &str) -> Result<Duration, String> {
    let bad =
        || format!("ttl {text:?}: expected a count with s, m, h or d (e.g. 1h), at most 366d");
    let text = text.trim();
    let (digits, unit_s) = match text.char_indices().last() {
        Some((i, 's')) => (&text[..i], 1),
        Some((i, 'm')) => (&text[..i], 60),
        Some((i, 'h')) => (&text[..i], 3600),
        Some((i, 'd')) => (&text[..i], 86_400),
        _ => (text, 1),
    };
    let count: u64 = digits.parse().map_err(|_| bad())?;
    let ttl = Duration::from_secs(count.checked_mul(unit_s).ok_or_else(bad)?);
    if ttl.is_zero() || ttl > MAX_TTL {
        return Err(bad());
    }
    Ok(ttl)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn key(byte: u8) -> TokenKey {
        TokenKey::from_bytes(&[byte; 32]).expect("32 bytes")
    }

    #[test]
    fn a_minted_token_verifies_until_it_expires() {
        let now = UNIX_EPOCH + Duration::from_secs(1_800_000_000);
        let token = key(7).mint("bunny", now + Duration::from_secs(3600));
        assert!(token.starts_with("cas1.") && !token.contains(['=', '+', '/']));
        let grant = key(7).verify(Some(&token), now).expect("valid");
        assert!(grant.allows("bunny") && !grant.allows("lion"));
        assert_eq!(grant.check("bunny", now), Ok(()));
        assert!(matches!(
            grant.check("lion", now),
            Err(TokenError::OtherModel { .. })
        ));
        let later = now + Duration::from_secs(3601);
        assert_eq!(
            key(7).verify(Some(&token), later),
            Err(TokenError::Expired { ago_s: 1 })
        );
        assert!(matches!(
            grant.check("bunny", later),
            Err(TokenError::Expired { .. })
        ));
        let all = key(7).mint(ANY_MODEL, now + Duration::from_secs(60));
        assert!(
            key(7)
                .verify(Some(&all), now)
                .expect("valid")
                .allows("lion")
        );
    }

    #[test]
    fn forged_altered_and_foreign_tokens_are_refused() {
        let now = UNIX_EPOCH + Duration::from_secs(1_800_000_000);
        let token = key(7).mint("bunny", now + Duration::from_secs(3600));
        assert_eq!(key(7).verify(None, now), Err(TokenError::Missing));
        assert_eq!(
            key(8).verify(Some(&token), now),
            Err(TokenError::NotIssuedHere)
        );
        // The payload changed to grant every model, the signature kept.
        let (_, rest) = token.split_once('.').expect("prefix");
        let (_, tag) = rest.split_once('.').expect("tag");
        let forged_payload = URL_SAFE_NO_PAD.encode(br#"{"model":"*","exp":4000000000}"#);
        let forged = format!("cas1.{forged_payload}.{tag}");
        assert_eq!(
            key(7).verify(Some(&forged), now),
            Err(TokenError::NotIssuedHere)
        );
        for junk in [
            "",
            ".",
            "cas1",
            "cas1..",
            "a.b.c",
            &"x".repeat(5000),
            "cas1.e30.!!",
        ] {
            assert_eq!(
                key(7).verify(Some(junk), now),
                Err(TokenError::NotIssuedHere),
                "{junk:.20}"
            );
        }
        // A valid signature over a payload that is not claims (signed by this key).
        let signed = format!("cas1.{}", URL_SAFE_NO_PAD.encode(b"[1,2]"));
        let tag = hmac::sign(&key(7).0, signed.as_bytes());
        let odd = format!("{signed}.{}", URL_SAFE_NO_PAD.encode(tag.as_ref()));
        assert_eq!(
            key(7).verify(Some(&odd), now),
            Err(TokenError::NotIssuedHere)
        );
    }

    #[test]
    fn short_keys_and_bad_lifetimes_are_refused() {
        assert!(TokenKey::from_bytes(&[1; 31]).is_none());
        assert_eq!(parse_ttl("90s"), Ok(Duration::from_secs(90)));
        assert_eq!(parse_ttl("15m"), Ok(Duration::from_secs(900)));
        assert_eq!(parse_ttl("1h"), Ok(Duration::from_secs(3600)));
        assert_eq!(parse_ttl("7d"), Ok(Duration::from_secs(7 * 86_400)));
        assert_eq!(parse_ttl("120"), Ok(Duration::from_secs(120)));
        for bad in ["", "0h", "h", "-1h", "1y", "367d", "99999999999999999999d"] {
            assert!(parse_ttl(bad).is_err(), "{bad}");
        }
    }
}

//! The server's update-latency histogram, read from its `/metrics` page (Prometheus text), so
//! `load` can put the server's own view of each update (View taken → Update written) next to
//! the one its clients see (View sent → Update received). The difference is time the View or
//! the Update spent waiting: in socket buffers, for a core, or behind other sessions.

use std::time::Duration;

use anyhow::{Context, bail};
use bytes::Bytes;
use http_body_util::{BodyExt, Empty, Limited};
use hyper_util::rt::TokioIo;
use tokio::net::TcpStream;

/// The histogram family `cas-server` exports (`server/src/net/metrics.rs`).
const FAMILY: &str = "cas_update_seconds_bucket";
/// A metrics page is a few kilobytes; anything far larger is not one.
const MAX_RESPONSE_BYTES: usize = 1 << 20;
const TIMEOUT: Duration = Duration::from_secs(5);

/// Cumulative bucket counts by upper bound (seconds, ascending, the last `+Inf`).
#[derive(Clone, Debug, PartialEq)]
pub struct Histogram {
    buckets: Vec<(f64, u64)>,
}

impl Histogram {
    /// The `cas_update_seconds_bucket` lines of a metrics page.
    pub fn parse(text: &str) -> anyhow::Result<Self> {
        let mut buckets = Vec::new();
        for line in text.lines() {
            let Some(rest) = line.strip_prefix(FAMILY) else {
                continue;
            };
            let parsed = rest
                .strip_prefix("{le=\"")
                .and_then(|r| r.split_once("\"} "))
                .and_then(|(bound, count)| {
                    let bound = match bound {
                        "+Inf" => f64::INFINITY,
                        b => b.parse::<f64>().ok()?,
                    };
                    Some((bound, count.trim().parse::<u64>().ok()?))
                });
            match parsed {
                Some(bucket) => buckets.push(bucket),
                None => bail!("unreadable histogram line {line:?}"),
            }
        }
        let ascending = buckets
            .windows(2)
            .all(|w| w[0].0 < w[1].0 && w[0].1 <= w[1].1);
        if buckets.is_empty() || !ascending || buckets.last().is_some_and(|b| b.0.is_finite()) {
            bail!("no well-formed {FAMILY} histogram on the page");
        }
        Ok(Histogram { buckets })
    }

    /// Updates counted between `earlier` and `self` (same buckets).
    pub fn since(&self, earlier: &Histogram) -> anyhow::Result<Histogram> {
        if self.buckets.len() != earlier.buckets.len() {
            bail!("the histogram's buckets changed between scrapes");
        }
        let buckets = self
            .buckets
            .iter()
            .zip(&earlier.buckets)
            .map(|(&(bound, now), &(b, then))| {
                if bound == b && now >= then {
                    Ok((bound, now - then))
                } else {
                    Err(anyhow::anyhow!(
                        "the histogram went backwards (server restarted?)"
                    ))
                }
            })
            .collect::<anyhow::Result<_>>()?;
        Ok(Histogram { buckets })
    }

    pub fn count(&self) -> u64 {
        self.buckets.last().map_or(0, |b| b.1)
    }

    /// The least bucket bound that at least `p` percent of the updates are under, seconds: an
    /// upper bound of the p-th percentile (the exact value is not in a histogram). None when
    /// empty; infinite when the percentile is past the last finite bucket.
    pub fn percentile_at_most(&self, p: f64) -> Option<f64> {
        let total = self.count();
        if total == 0 {
            return None;
        }
        let needed = ((p / 100.0) * total as f64).ceil().max(1.0) as u64;
        self.buckets
            .iter()
            .find(|&&(_, count)| count >= needed)
            .map(|b| b.0)
    }
}

/// `http://HOST:PORT/PATH` on loopback → (authority, path).
fn split_url(url: &str) -> anyhow::Result<(&str, &str)> {
    let rest = url
        .strip_prefix("http://")
        .with_context(|| format!("metrics URL {url:?}: expected http://HOST:PORT/metrics"))?;
    let (authority, path) = match rest.find('/') {
        Some(slash) => rest.split_at(slash),
        None => (rest, "/"),
    };
    let host = authority.rsplit_once(':').map_or(authority, |(h, _)| h);
    if !super::is_loopback_host(host) {
        bail!("metrics are read from a loopback server only (got host {host:?})");
    }
    Ok((authority, path))
}

/// Refuses a URL [`fetch`] would refuse, before any session is opened.
pub fn check_url(url: &str) -> anyhow::Result<()> {
    split_url(url).map(|_| ())
}

/// Fetches and parses the histogram from a loopback `/metrics` URL.
pub async fn fetch(url: &str) -> anyhow::Result<Histogram> {
    let (authority, path) = split_url(url)?;
    let body = tokio::time::timeout(TIMEOUT, get(authority, path))
        .await
        .with_context(|| format!("{url}: no answer in {TIMEOUT:?}"))??;
    Histogram::parse(&body).with_context(|| format!("reading {url}"))
}

/// One GET over HTTP/1.1 (hyper's client); the page must be 200 and at most
/// [`MAX_RESPONSE_BYTES`].
async fn get(authority: &str, path: &str) -> anyhow::Result<String> {
    let stream = TcpStream::connect(authority)
        .await
        .with_context(|| format!("connecting to {authority}"))?;
    let (mut sender, conn) = hyper::client::conn::http1::handshake(TokioIo::new(stream))
        .await
        .context("HTTP handshake")?;
    // The connection is driven beside the request; it ends when the response has been read.
    tokio::spawn(async move {
        let _ = conn.await;
    });
    let request = hyper::Request::get(path)
        .header(hyper::header::HOST, authority)
        .body(Empty::<Bytes>::new())?;
    let response = sender.send_request(request).await?;
    if response.status() != hyper::StatusCode::OK {
        bail!("metrics request answered {}", response.status());
    }
    let body = Limited::new(response.into_body(), MAX_RESPONSE_BYTES)
        .collect()
        .await
        .map_err(|e| anyhow::anyhow!("reading the metrics page: {e}"))?
        .to_bytes();
    String::from_utf8(body.to_vec()).context("the metrics page is not UTF-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    const PAGE: &str = "# TYPE cas_update_seconds histogram\n\
        cas_update_seconds_bucket{le=\"0.001\"} 90\n\
        cas_update_seconds_bucket{le=\"0.005\"} 98\n\
        cas_update_seconds_bucket{le=\"0.05\"} 100\n\
        cas_update_seconds_bucket{le=\"+Inf\"} 100\n\
        cas_update_seconds_sum 0.2\ncas_update_seconds_count 100\n";

    #[test]
    fn reads_percentile_bounds_from_a_histogram_delta() {
        let now = Histogram::parse(PAGE).unwrap();
        assert_eq!(now.count(), 100);
        assert_eq!(now.percentile_at_most(50.0), Some(0.001));
        assert_eq!(now.percentile_at_most(90.0), Some(0.001));
        assert_eq!(now.percentile_at_most(91.0), Some(0.005));
        assert_eq!(now.percentile_at_most(99.0), Some(0.05));
        let before = Histogram::parse(
            "cas_update_seconds_bucket{le=\"0.001\"} 0\n\
             cas_update_seconds_bucket{le=\"0.005\"} 8\n\
             cas_update_seconds_bucket{le=\"0.05\"} 10\n\
             cas_update_seconds_bucket{le=\"+Inf\"} 10\n",
        )
        .unwrap();
        let delta = now.since(&before).unwrap();
        // In between: 90 under 1 ms, 0 more under 5 ms, none after.
        assert_eq!(delta.count(), 90);
        assert_eq!(delta.percentile_at_most(99.0), Some(0.001));
        assert_eq!(delta.since(&delta).unwrap().percentile_at_most(50.0), None);
    }

    #[test]
    fn refuses_malformed_pages_and_remote_hosts() {
        assert!(Histogram::parse("").is_err());
        assert!(Histogram::parse("cas_update_seconds_bucket{le=\"x\"} 1\n").is_err());
        // Not cumulative, or no +Inf bucket.
        let shuffled = PAGE.replace("} 98", "} 80");
        assert!(Histogram::parse(&shuffled).is_err());
        assert!(Histogram::parse(&PAGE.replace("+Inf", "9")).is_err());
        // A restarted server's counters go back.
        let now = Histogram::parse(PAGE).unwrap();
        let later = Histogram::parse(&PAGE.replace("} 100", "} 99")).unwrap();
        assert!(later.since(&now).is_err());
        assert_eq!(
            split_url("http://127.0.0.1:8080/metrics").unwrap(),
            ("127.0.0.1:8080", "/metrics")
        );
        assert!(split_url("http://10.1.2.3:8080/metrics").is_err());
        assert!(split_url("tcp://127.0.0.1:8080").is_err());
    }
}

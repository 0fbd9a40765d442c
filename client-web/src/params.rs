//! The page's URL parameters: `?model=NAME`, `?server=ws://HOST:PORT/ws` (for static hosting
//! away from the server; default: `/ws` on the page's own origin), `?mode=view|demand`,
//! `?path=orbit:DIST,FRAMES` (a scripted camera, as the desktop's headless runs take),
//! `?budget_kib=N` (byte budget per Update), `?cpu=1` / `?gpu=1` (force the CPU or the GPU
//! generation path; by default a software WebGPU adapter gets the CPU one), `?msaa=1|4` (samples per pixel of the GPU view; 4 where supported by default) and
//! `?up=y|z` (the model's up axis for the mouse camera; guessed from its box by default),
//! `?sun=DX,DY,DZ[,RADIANS]` or `?light=X,Y,Z[,RADIUS]` with `?shadows=hard|soft|off`
//! (server-computed shadows from that light, model coordinates; hard by default).
//! An access token goes in the fragment, `#token=…`, which the browser sends to no server.
//! Pure string handling, so it is tested natively.

use cas_client::camera_path::{CameraPath, PathError};
use cas_protocol::msg::{LightRequest, LightSource, ShadowKind, parse_light_values};
use thiserror::Error;

/// A parameter the page cannot use.
#[derive(Clone, Debug, Error, PartialEq, Eq)]
pub enum ParamError {
    #[error("server={0:?}: expected ws://HOST:PORT/PATH or wss://HOST:PORT/PATH")]
    BadServer(String),
    #[error("mode={0:?}: expected view or demand")]
    BadMode(String),
    #[error("msaa={0:?}: expected 1 or 4")]
    BadMsaa(String),
    #[error("cpu=1 and gpu=1 together: ask for one generation path")]
    BothPaths,
    #[error("up={0:?}: expected y or z")]
    BadUp(String),
    #[error("{name}={value:?}: {why}")]
    BadLight {
        name: &'static str,
        value: String,
        why: String,
    },
    #[error("shadows={0:?}: expected hard, soft or off")]
    BadShadows(String),
    #[error("shadows= needs sun=DX,DY,DZ[,RADIANS] or light=X,Y,Z[,RADIUS]")]
    ShadowsWithoutLight,
    #[error("{name}={value:?}: expected a whole number")]
    BadNumber { name: &'static str, value: String },
    #[error(transparent)]
    BadPath(#[from] PathError),
    #[error(
        "token= belongs after # in the address (…#token=…), where the browser sends it to no \
         server and no log"
    )]
    TokenInQuery,
}

/// View-dependent refinement of the whole view, or on-demand refinement of a window.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PageMode {
    #[default]
    View,
    /// The centre half of the view (both axes) is the refinement window.
    Demand,
}

/// Which path generates the points.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PathChoice {
    /// GPU generation on a hardware WebGPU adapter; CPU generation and the software
    /// rasteriser on WebGL2 and on a software (CPU) WebGPU adapter, where they are faster.
    #[default]
    Auto,
    Cpu,
    Gpu,
}

/// Everything the URL asks for.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PageParams {
    pub model: Option<String>,
    pub server: Option<String>,
    pub mode: PageMode,
    pub path: Option<CameraPath>,
    pub budget_kib: Option<u32>,
    pub generation: PathChoice,
    pub msaa: Option<u32>,
    /// `true` for z-up (LIDAR), `false` for y-up; `None`: guessed.
    pub z_up: Option<bool>,
    /// Shadows from this light (the server computes them).
    pub light: Option<LightRequest>,
}

/// `%XX` and `+` decoding of one query component; malformed escapes stay as written.
pub fn percent_decode(text: &str) -> String {
    let bytes = text.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'+' => out.push(b' '),
            b'%' if i + 2 < bytes.len() => {
                let hex = std::str::from_utf8(&bytes[i + 1..i + 3]).ok();
                match hex.and_then(|h| u8::from_str_radix(h, 16).ok()) {
                    Some(b) => {
                        out.push(b);
                        i += 2;
                    }
                    None => out.push(b'%'),
                }
            }
            b => out.push(b),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// Name/value pairs of a query string (with or without the leading `?`).
pub fn query_pairs(query: &str) -> Vec<(String, String)> {
    query
        .trim_start_matches('?')
        .split('&')
        .filter(|p| !p.is_empty())
        .map(|p| match p.split_once('=') {
            Some((k, v)) => (percent_decode(k), percent_decode(v)),
            None => (percent_decode(p), String::new()),
        })
        .collect()
}

/// The access token of `location.hash` (`#token=…`, among other `&`-separated pairs).
pub fn token_from_fragment(fragment: &str) -> Option<String> {
    query_pairs(fragment.trim_start_matches('#'))
        .into_iter()
        .find(|(name, _)| name == "token")
        .map(|(_, value)| value.trim().to_owned())
        .filter(|t| !t.is_empty())
}

fn truthy(value: &str) -> bool {
    matches!(value, "" | "1" | "true" | "yes" | "on")
}

impl PageParams {
    /// Parses `location.search`; unknown names are ignored, bad values are errors.
    pub fn parse(query: &str) -> Result<Self, ParamError> {
        let mut p = PageParams::default();
        let mut source = None;
        let mut shadows = None;
        for (name, value) in query_pairs(query) {
            match name.as_str() {
                "sun" | "light" => {
                    let name = if name == "sun" { "sun" } else { "light" };
                    let values =
                        parse_light_values(&value).map_err(|why| ParamError::BadLight {
                            name,
                            value: value.clone(),
                            why,
                        })?;
                    source = Some(LightSource::from_values(values, name == "sun"));
                }
                "shadows" => {
                    shadows = Some(match value.as_str() {
                        "hard" => Some(ShadowKind::Hard),
                        "soft" => Some(ShadowKind::Soft),
                        "off" => None,
                        _ => return Err(ParamError::BadShadows(value)),
                    })
                }
                "model" if !value.is_empty() => p.model = Some(value),
                "server" => {
                    if !(value.starts_with("ws://") || value.starts_with("wss://")) {
                        return Err(ParamError::BadServer(value));
                    }
                    p.server = Some(value);
                }
                "mode" => {
                    p.mode = match value.as_str() {
                        "view" => PageMode::View,
                        "demand" => PageMode::Demand,
                        _ => return Err(ParamError::BadMode(value)),
                    }
                }
                "path" => p.path = Some(CameraPath::parse(&value)?),
                "budget_kib" => {
                    let kib = value.parse::<u32>().map_err(|_| ParamError::BadNumber {
                        name: "budget_kib",
                        value: value.clone(),
                    })?;
                    p.budget_kib = Some(kib.max(1));
                }
                "cpu" | "gpu" if truthy(&value) => {
                    let asked = if name == "cpu" {
                        PathChoice::Cpu
                    } else {
                        PathChoice::Gpu
                    };
                    if p.generation != PathChoice::Auto && p.generation != asked {
                        return Err(ParamError::BothPaths);
                    }
                    p.generation = asked;
                }
                "up" => {
                    p.z_up = match value.as_str() {
                        "y" => Some(false),
                        "z" => Some(true),
                        _ => return Err(ParamError::BadUp(value)),
                    }
                }
                "token" => return Err(ParamError::TokenInQuery),
                "msaa" => {
                    p.msaa = match value.as_str() {
                        "1" => Some(1),
                        "4" => Some(4),
                        _ => return Err(ParamError::BadMsaa(value)),
                    }
                }
                _ => {}
            }
        }
        p.light = LightRequest::from_options(source, shadows)
            .map_err(|_| ParamError::ShadowsWithoutLight)?;
        Ok(p)
    }

    /// The WebSocket to use: `?server=` or `/ws` on the page's origin
    /// (`protocol` as `location.protocol`, e.g. `"https:"`; `host` as `location.host`).
    pub fn ws_url(&self, protocol: &str, host: &str) -> String {
        match &self.server {
            Some(url) => url.clone(),
            None => {
                let scheme = if protocol == "https:" { "wss" } else { "ws" };
                format!("{scheme}://{host}/ws")
            }
        }
    }

    /// Budget per Update in bytes.
    pub fn budget_bytes(&self) -> Option<u32> {
        self.budget_kib.map(|k| k.saturating_mul(1024))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_token_comes_from_the_fragment_only() {
        assert_eq!(
            token_from_fragment("#token=cas1.eyJ9.ab-_"),
            Some("cas1.eyJ9.ab-_".into())
        );
        assert_eq!(
            token_from_fragment("#x=1&token=cas1.a.b"),
            Some("cas1.a.b".into())
        );
        assert_eq!(token_from_fragment(""), None);
        assert_eq!(token_from_fragment("#token="), None);
        assert_eq!(
            PageParams::parse("?model=bunny&token=cas1.a.b"),
            Err(ParamError::TokenInQuery)
        );
    }
    use cas_client::camera_path::PathKind;

    #[test]
    fn lights_and_shadows_are_read_and_bad_ones_refused() {
        let p = PageParams::parse("?sun=0.4%2C1%2C0.3&shadows=soft").expect("valid");
        assert_eq!(
            p.light,
            Some(LightRequest {
                source: LightSource::Directional {
                    toward: [0.4, 1.0, 0.3],
                    angular_radius_rad: 0.0,
                },
                shadows: ShadowKind::Soft,
            })
        );
        let p = PageParams::parse("?light=-1,2,3,0.5").expect("valid");
        assert_eq!(p.light.map(|l| l.shadows), Some(ShadowKind::Hard));
        assert_eq!(
            PageParams::parse("?sun=0,1,0&shadows=off")
                .expect("valid")
                .light,
            None
        );
        assert_eq!(PageParams::parse("").expect("valid").light, None);
        assert_eq!(
            PageParams::parse("?shadows=hard"),
            Err(ParamError::ShadowsWithoutLight)
        );
        assert!(matches!(
            PageParams::parse("?sun=1,2"),
            Err(ParamError::BadLight { name: "sun", .. })
        ));
        assert!(matches!(
            PageParams::parse("?sun=0,1,0&shadows=dark"),
            Err(ParamError::BadShadows(_))
        ));
    }

    #[test]
    fn every_parameter_is_read() {
        let p = PageParams::parse(
            "?model=lion-takanawa&server=ws%3A%2F%2F10.0.0.2%3A9000%2Fws&mode=demand\
             &path=orbit%3A3%2C60&budget_kib=64&cpu=1&msaa=1&up=z&other=x",
        )
        .expect("valid");
        assert_eq!(p.model.as_deref(), Some("lion-takanawa"));
        assert_eq!(p.server.as_deref(), Some("ws://10.0.0.2:9000/ws"));
        assert_eq!(p.mode, PageMode::Demand);
        let path = p.path.expect("path");
        assert_eq!(path.frames, 60);
        assert_eq!(
            path.kind,
            PathKind::Orbit {
                distance_radii: 3.0
            }
        );
        assert_eq!(p.budget_bytes(), Some(64 * 1024));
        assert_eq!(p.generation, PathChoice::Cpu);
        assert_eq!(p.msaa, Some(1));
        assert_eq!(p.z_up, Some(true));
    }

    #[test]
    fn defaults_use_the_pages_origin() {
        let p = PageParams::parse("").expect("empty is valid");
        assert_eq!(p, PageParams::default());
        assert_eq!(
            p.ws_url("http:", "127.0.0.1:8080"),
            "ws://127.0.0.1:8080/ws"
        );
        assert_eq!(p.ws_url("https:", "example.org"), "wss://example.org/ws");
        let q = PageParams::parse("server=ws://h:1/ws").expect("valid");
        assert_eq!(q.ws_url("https:", "example.org"), "ws://h:1/ws");
    }

    #[test]
    fn bad_values_are_errors() {
        assert_eq!(
            PageParams::parse("server=http://h/ws"),
            Err(ParamError::BadServer("http://h/ws".into()))
        );
        assert_eq!(
            PageParams::parse("mode=fast"),
            Err(ParamError::BadMode("fast".into()))
        );
        assert!(matches!(
            PageParams::parse("budget_kib=-3"),
            Err(ParamError::BadNumber { .. })
        ));
        assert_eq!(
            PageParams::parse("up=x"),
            Err(ParamError::BadUp("x".into()))
        );
        assert_eq!(
            PageParams::parse("msaa=2"),
            Err(ParamError::BadMsaa("2".into()))
        );
        assert_eq!(PageParams::parse("cpu=1&gpu=1"), Err(ParamError::BothPaths));
        assert_eq!(
            PageParams::parse("gpu=1&cpu=0").map(|p| p.generation),
            Ok(PathChoice::Gpu)
        );
        assert!(matches!(
            PageParams::parse("path=spiral:1,2"),
            Err(ParamError::BadPath(_))
        ));
    }

    #[test]
    fn percent_decoding_keeps_malformed_escapes() {
        assert_eq!(percent_decode("a%20b+c"), "a b c");
        assert_eq!(percent_decode("100%"), "100%");
        assert_eq!(percent_decode("%zz%4"), "%zz%4");
        assert_eq!(percent_decode("%C3%A9"), "é");
    }
}

//! `unigesture serve`: the local web viewer. The page (`viewer/`, embedded in the binary) plays
//! BVH with its audio in sync and generates from an uploaded WAV through a small JSON API:
//!
//! - `GET /api/info`: skeletons, styles, defaults, limits and the file the page opens with;
//! - `POST /api/generate?skeleton=&style=&style_to=&gamma=&seed=&steps=&ik=` with the WAV as
//!   the body: generates and answers `{id, frames, fps, seconds, bvh, audio, ...}`;
//! - `GET /api/result/ID.bvh` (add `?download=1` for an attachment) and `/api/result/ID.wav`;
//! - `GET /api/live?skeleton=&style=&seed=&rate=&lookahead=`, a WebSocket: microphone samples
//!   in, streamed motion out ([`App::live`]).
//!
//! Requests are handled one at a time on the thread that owns the model. Uploads are capped
//! before they are read, results live in memory (the newest [`KEEP`]), and nothing a client
//! sends is ever used as a file path: results are named by a server-side counter.

use std::collections::VecDeque;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::Args;
use serde_json::json;
use tiny_http::{Header, Method, Request, Response, Server, StatusCode};
use ug_data::Style;
use ug_generate::diffusion::GenerateOptions;
use ug_generate::stream::{StreamConfig, Streamer};
use ug_generate::{Generator, Layout, Request as GenerateRequest, Speech};
use ug_models::diffusion::Sampler;

use super::Context;
use super::FeatureArgs;

#[derive(Debug, Args)]
pub struct ServeArgs {
    /// A diffusion run to generate with (default: the embedded demo model).
    #[arg(long, value_name = "RUN")]
    pub run: Option<PathBuf>,
    /// Decode with this retargeting run (one extended by `unigesture add-skeleton`), so that the
    /// viewer offers its added skeletons too.
    #[arg(long, value_name = "RUN")]
    pub retarget: Option<PathBuf>,
    /// Port to listen on (0 picks a free one and prints it).
    #[arg(long, default_value_t = 8080)]
    pub port: u16,
    /// Address to bind. The default serves this machine only; anything else exposes the
    /// generator to the network.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Largest WAV upload accepted, in MB.
    #[arg(long, default_value_t = 20.0, value_name = "MB")]
    pub max_upload_mb: f64,
    /// Longest speech accepted for generation, in seconds.
    #[arg(long, default_value_t = 120.0, value_name = "S")]
    pub max_seconds: f64,
    /// A BVH file (and --audio) the page opens with.
    #[arg(long, value_name = "BVH")]
    pub bvh: Option<PathBuf>,
    /// The speech of --bvh.
    #[arg(long, value_name = "WAV", requires = "bvh")]
    pub audio: Option<PathBuf>,
    /// For a run trained on WavLM features: the same checkpoint.
    #[command(flatten)]
    pub features: FeatureArgs,
}

/// Results kept for download.
const KEEP: usize = 16;

/// The embedded page: (URL path, content type, bytes).
const ASSETS: &[(&str, &str, &[u8])] = &[
    ("/", "text/html; charset=utf-8", include_bytes!("../../../../viewer/index.html")),
    ("/app.js", "text/javascript; charset=utf-8", include_bytes!("../../../../viewer/app.js")),
    ("/style.css", "text/css; charset=utf-8", include_bytes!("../../../../viewer/style.css")),
    (
        "/vendor/three-bundle.js",
        "text/javascript; charset=utf-8",
        include_bytes!("../../../../viewer/vendor/three-bundle.js"),
    ),
];

struct Stored {
    id: u64,
    bvh: Vec<u8>,
    wav: Vec<u8>,
    name: String,
}

struct App {
    generator: Generator,
    model: String,
    max_upload: usize,
    max_seconds: f64,
    results: VecDeque<Stored>,
    next_id: u64,
    /// (name, bvh, wav) the page opens with.
    initial: Option<(String, Vec<u8>, Option<Vec<u8>>)>,
    /// WavLM features for runs trained on them.
    wavlm: Option<std::sync::Arc<ug_generate::features::WavLmFeatures>>,
    feature_cache: std::path::PathBuf,
}

/// An error answered to the client: status and a one-line message.
struct HttpError(u16, String);

impl<E: std::fmt::Display> From<E> for HttpError {
    fn from(e: E) -> Self {
        HttpError(500, e.to_string())
    }
}

fn bad(msg: impl Into<String>) -> HttpError {
    HttpError(400, msg.into())
}

pub fn run(args: &ServeArgs, ctx: &Context) -> anyhow::Result<ExitCode> {
    anyhow::ensure!(args.max_upload_mb > 0.0, "--max-upload-mb must be positive");
    let generator = super::diffusion::open_generator_with(args.run.as_deref(), args.retarget.as_deref())?;
    let wavlm = super::wavlm_features_for(&args.features, Some(&generator.run().config.features))?;
    super::check_features(generator.run(), wavlm.as_ref())?;
    let wavlm = wavlm.map(std::sync::Arc::new);
    // Features of uploads are cached in a folder that goes away with the server.
    let feature_cache = tempfile::tempdir()?;
    let initial = match &args.bvh {
        Some(b) => {
            // Read now, so a bad path fails before the server starts; checked as BVH too.
            ug_motion::read_bvh(b, &ug_motion::ReadOptions::default())?;
            let bvh = std::fs::read(b).with_context(|| b.display().to_string())?;
            let wav = match &args.audio {
                Some(a) => {
                    ug_audio::read_wav(a)?;
                    Some(std::fs::read(a).with_context(|| a.display().to_string())?)
                }
                None => None,
            };
            let name = b.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            Some((name, bvh, wav))
        }
        None => None,
    };
    let server = Server::http((args.host.as_str(), args.port))
        .map_err(|e| anyhow::anyhow!("cannot listen on {}:{}: {e}", args.host, args.port))?;
    let addr = server.server_addr().to_ip().context("the server has no IP address")?;
    let model = match &args.run {
        Some(p) => p.display().to_string(),
        None => "the embedded demo model".to_string(),
    };
    let mut app = App {
        generator,
        model,
        max_upload: (args.max_upload_mb * 1e6) as usize,
        max_seconds: args.max_seconds,
        results: VecDeque::new(),
        next_id: 1,
        initial,
        wavlm,
        feature_cache: feature_cache.path().to_path_buf(),
    };
    // The first stdout line is the address (tests and scripts read it).
    println!("unigesture viewer on http://{addr}/ (Ctrl-C to stop)");
    use std::io::Write as _;
    std::io::stdout().flush()?;
    for request in server.incoming_requests() {
        let (method, url) = (request.method().clone(), request.url().to_string());
        let clock = std::time::Instant::now();
        let status = app.handle(request, ctx);
        tracing::info!("{method} {url} → {status} in {:.0} ms", clock.elapsed().as_secs_f64() * 1e3);
    }
    Ok(ExitCode::SUCCESS)
}

fn header(name: &str, value: &str) -> Header {
    #[allow(clippy::expect_used)]
    Header::from_bytes(name.as_bytes(), value.as_bytes()).expect("a valid header")
}

fn respond(request: Request, status: u16, content_type: &str, body: Vec<u8>, extra: &[(&str, String)]) -> u16 {
    let mut response = Response::from_data(body)
        .with_status_code(StatusCode(status))
        .with_header(header("Content-Type", content_type))
        .with_header(header("Cache-Control", "no-store"))
        .with_header(header("X-Content-Type-Options", "nosniff"));
    for (k, v) in extra {
        response.add_header(header(k, v));
    }
    // A client that went away is not the server's problem.
    let _ = request.respond(response);
    status
}

fn respond_json(request: Request, status: u16, value: serde_json::Value) -> u16 {
    respond(request, status, "application/json", value.to_string().into_bytes(), &[])
}

/// `key=value` pairs of a query string, percent-decoded.
fn query(url: &str) -> Vec<(String, String)> {
    let Some((_, q)) = url.split_once('?') else { return Vec::new() };
    q.split('&')
        .filter(|p| !p.is_empty())
        .map(|p| {
            let (k, v) = p.split_once('=').unwrap_or((p, ""));
            (decode(k), decode(v))
        })
        .collect()
}

fn decode(s: &str) -> String {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        match bytes[i] {
            b'+' => out.push(b' '),
            b'%' => match std::str::from_utf8(&bytes[i + 1..(i + 3).min(bytes.len())])
                .ok()
                .filter(|h| h.len() == 2)
                .and_then(|h| u8::from_str_radix(h, 16).ok())
            {
                Some(b) => {
                    out.push(b);
                    i += 2;
                }
                None => out.push(b'%'),
            },
            b => out.push(b),
        }
        i += 1;
    }
    String::from_utf8_lossy(&out).into_owned()
}

impl App {
    fn handle(&mut self, request: Request, ctx: &Context) -> u16 {
        let url = request.url().to_string();
        let path = url.split('?').next().unwrap_or("/").to_string();
        let method = request.method().clone();
        if let Some((_, kind, body)) =
            ASSETS.iter().find(|(p, _, _)| *p == path || (path == "/index.html" && *p == "/"))
        {
            if method != Method::Get && method != Method::Head {
                return respond(request, 405, "text/plain", b"GET only".to_vec(), &[]);
            }
            return respond(request, 200, kind, body.to_vec(), &[]);
        }
        match (method, path.as_str()) {
            (Method::Get, "/api/info") => {
                let info = self.info();
                respond_json(request, 200, info)
            }
            (Method::Post, "/api/generate") => match self.generate(request, &url, ctx) {
                Ok((request, value)) => respond_json(request, 200, value),
                Err((request, HttpError(status, msg))) => respond_json(request, status, json!({ "error": msg })),
            },
            (Method::Get, p) if p.starts_with("/api/result/") => self.result(request, &p["/api/result/".len()..], &url),
            (Method::Get, "/api/initial.bvh") => match &self.initial {
                Some((_, bvh, _)) => respond(request, 200, "text/plain; charset=utf-8", bvh.clone(), &[]),
                None => respond(request, 404, "text/plain", b"no initial file".to_vec(), &[]),
            },
            (Method::Get, "/api/initial.wav") => match self.initial.as_ref().and_then(|i| i.2.as_ref()) {
                Some(wav) => respond(request, 200, "audio/wav", wav.clone(), &[]),
                None => respond(request, 404, "text/plain", b"no initial audio".to_vec(), &[]),
            },
            (Method::Get, "/api/live") => self.live(request, &url),
            (Method::Get, "/favicon.ico") => respond(request, 204, "text/plain", Vec::new(), &[]),
            _ => respond(request, 404, "text/plain", format!("not found: {path}").into_bytes(), &[]),
        }
    }

    /// `GET /api/live`, a WebSocket: the page's microphone in (binary messages of 32-bit float
    /// mono samples at `rate` Hz; the text message `end` or a close ends the speech), motion out
    /// as it is made (`unigesture stream`'s JSON: a `skeleton` message, then `frames` messages of
    /// frame objects, then `end`). The query takes `skeleton`, `style`, `seed`, `rate` and
    /// `lookahead`. One session runs at a time, on the thread that owns the model.
    fn live(&mut self, request: Request, url: &str) -> u16 {
        let field = |name: &'static str| {
            request.headers().iter().find(|h| h.field.equiv(name)).map(|h| h.value.as_str().to_string())
        };
        let upgrade = field("Upgrade").is_some_and(|v| v.eq_ignore_ascii_case("websocket"));
        let Some(key) = field("Sec-WebSocket-Key").filter(|_| upgrade) else {
            return respond(
                request,
                426,
                "text/plain",
                b"Live mode needs a WebSocket connection".to_vec(),
                &[("Upgrade", "websocket".to_string())],
            );
        };
        let (options, config, rate) = match self.live_options(url) {
            Ok(v) => v,
            Err(HttpError(status, msg)) => return respond_json(request, status, json!({ "error": msg })),
        };
        let accept = tungstenite::handshake::derive_accept_key(key.as_bytes());
        let response = Response::empty(StatusCode(101)).with_header(header("Sec-WebSocket-Accept", &accept));
        let stream = request.upgrade("websocket", response);
        let limits = tungstenite::protocol::WebSocketConfig::default()
            .max_message_size(Some(1 << 20))
            .max_frame_size(Some(1 << 20));
        let mut ws = tungstenite::WebSocket::from_raw_socket(stream, tungstenite::protocol::Role::Server, Some(limits));
        if let Err(e) = self.live_session(&mut ws, options, config, rate) {
            // A page that went away ends its session; anything else is reported to it.
            if let Some(tungstenite::Error::Io(io)) = e.downcast_ref::<tungstenite::Error>()
                && matches!(io.kind(), std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::ConnectionReset)
            {
                tracing::info!("live session: the page went away");
                return 101;
            }
            tracing::warn!("live session: {e:#}");
            let _ =
                ws.send(tungstenite::Message::text(json!({ "type": "error", "error": format!("{e:#}") }).to_string()));
        }
        let _ = ws.close(None);
        // Read until the client's close arrives, so the close handshake completes.
        while ws.read().is_ok() {}
        101
    }

    /// The options of a live session: [`App::options`]'s, `rate` (the page's sample rate) and
    /// `lookahead` (seconds).
    fn live_options(&self, url: &str) -> Result<(GenerateOptions, StreamConfig, u32), HttpError> {
        let (mut rate, mut lookahead) = (16_000u32, StreamConfig::default().lookahead);
        let mut rest = Vec::new();
        for (k, v) in query(url) {
            match k.as_str() {
                "rate" => {
                    rate = v
                        .parse()
                        .ok()
                        .filter(|r| ug_audio::live::RATES.contains(r))
                        .ok_or_else(|| bad(format!("rate '{v}' must be a sample rate of 8000 to 192000 Hz")))?
                }
                "lookahead" => {
                    lookahead = v
                        .parse()
                        .ok()
                        .filter(|l: &f64| (0.0..=3.0).contains(l))
                        .ok_or_else(|| bad(format!("lookahead '{v}' must be 0 to 3 seconds")))?
                }
                "steps" | "ik" | "style_to" | "gamma" => {
                    return Err(bad(format!("'{k}' is not a live-mode parameter")));
                }
                _ => rest.push(format!("{}={}", k, v.replace('&', "%26"))),
            }
        }
        let (mut options, _, _) = self.options(&format!("/?{}", rest.join("&")))?;
        options.sampler = ug_generate::stream::default_sampler(self.generator.run());
        options.use_vq = false;
        Ok((options, StreamConfig { lookahead, ..StreamConfig::default() }, rate))
    }

    fn live_session(
        &self,
        ws: &mut tungstenite::WebSocket<Box<dyn tiny_http::ReadWrite + Send>>,
        options: GenerateOptions,
        config: StreamConfig,
        rate: u32,
    ) -> anyhow::Result<()> {
        use tungstenite::Message;
        let sampler = options.sampler;
        let mut streamer = Streamer::new(self.generator.run(), options, Layout::Virtual, config.clone())?;
        let mut resampler = ug_audio::StreamResampler::new(rate, ug_audio::SAMPLE_RATE)?;
        let mut header = false;
        let mut send =
            |ws: &mut tungstenite::WebSocket<_>, chunks: Vec<ug_generate::stream::StreamChunk>| -> anyhow::Result<()> {
                if let Some(first) = chunks.first().filter(|_| !header) {
                    // The skeleton of the output layout, with the first frames.
                    let line = super::stream::skeleton_line(first.motion.skeleton(), &config, sampler);
                    ws.send(Message::text(line.to_string()))?;
                    header = true;
                }
                let frames: Vec<serde_json::Value> = chunks.iter().flat_map(super::stream::frame_lines).collect();
                if !frames.is_empty() {
                    ws.send(Message::text(json!({ "type": "frames", "frames": frames }).to_string()))?;
                }
                Ok(())
            };
        loop {
            match ws.read() {
                Ok(Message::Binary(bytes)) => {
                    anyhow::ensure!(bytes.len() % 4 == 0, "audio messages must hold 32-bit float samples");
                    let samples: Vec<f32> =
                        bytes.chunks_exact(4).map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]])).collect();
                    let chunks = streamer.push(&resampler.push(&samples)?)?;
                    send(ws, chunks)?;
                }
                Ok(Message::Text(t)) if t.as_str() == "end" => break,
                Ok(Message::Close(_)) => break,
                Ok(_) => {}
                Err(tungstenite::Error::ConnectionClosed | tungstenite::Error::AlreadyClosed) => return Ok(()),
                Err(e) => return Err(e.into()),
            }
        }
        let mut chunks = streamer.push(&resampler.finish()?)?;
        if streamer.received() > 0 {
            chunks.extend(streamer.finish()?);
        }
        send(ws, chunks)?;
        let end =
            json!({ "type": "end", "frames": streamer.emitted(), "seconds": streamer.received() as f64 / 16_000.0 });
        ws.send(Message::text(end.to_string()))?;
        Ok(())
    }

    fn info(&self) -> serde_json::Value {
        let skeletons: Vec<&str> = self.generator.skeleton_names();
        let initial = self.initial.as_ref().map(|(name, _, wav)| {
            json!({ "name": name, "bvh": "/api/initial.bvh", "audio": wav.as_ref().map(|_| "/api/initial.wav") })
        });
        json!({
            "model": self.model,
            "skeletons": skeletons,
            "styles": Style::ALL.map(|s| s.name()),
            "defaults": { "style": "Neutral", "gamma": 1.0, "seed": 123456, "steps": 50 },
            "steps": [10, 20, 25, 40, 50, 100, 125, 200, 250, 500, 1000],
            "max_upload_bytes": self.max_upload,
            "max_seconds": self.max_seconds,
            "has_vq": self.generator.run().vq.is_some(),
            "initial": initial,
        })
    }

    fn options(&self, url: &str) -> Result<(GenerateOptions, bool, String), HttpError> {
        let mut o = GenerateOptions::default();
        let (mut ik, mut gamma, mut style_to) = (false, None, None);
        let style = |v: &str| Style::from_label(v).ok_or_else(|| bad(format!("unknown style '{v}'")));
        for (k, v) in query(url) {
            match k.as_str() {
                "skeleton" => o.skeleton = self.generator.skeleton(&v).map_err(|e| bad(e.to_string()))?,
                "style" => o.style = style(&v)?,
                "style_to" if v.is_empty() => {}
                "style_to" => style_to = Some(style(&v)?),
                "gamma" => {
                    gamma = Some(
                        v.parse::<f64>()
                            .ok()
                            .filter(|g| g.is_finite() && (0.0..=3.0).contains(g))
                            .ok_or_else(|| bad(format!("gamma '{v}' must be a number in [0, 3]")))?,
                    )
                }
                "seed" => o.seed = v.parse().map_err(|_| bad(format!("seed '{v}' must be a whole number")))?,
                "steps" => {
                    let steps = v.parse::<usize>().ok().filter(|s| *s > 0 && 1000 % s == 0);
                    let steps = steps.ok_or_else(|| bad(format!("steps '{v}' must divide 1000 (e.g. 25, 50)")))?;
                    o.sampler = Sampler::Ddim { steps, eta: 0.0 };
                }
                "ik" => ik = matches!(v.as_str(), "1" | "true" | "on"),
                _ => return Err(bad(format!("unknown parameter '{k}'"))),
            }
        }
        match (style_to, gamma) {
            (Some(to), g) => o.style_to = Some((to, g.unwrap_or(0.5))),
            (None, Some(_)) => return Err(bad("gamma needs style_to (the style to blend with)")),
            (None, None) => {}
        }
        let name = format!("{}-{}", self.generator.skeleton_names()[o.skeleton], o.style.name().to_ascii_lowercase());
        Ok((o, ik, name))
    }

    #[allow(clippy::result_large_err)]
    fn generate(
        &mut self,
        mut request: Request,
        url: &str,
        ctx: &Context,
    ) -> Result<(Request, serde_json::Value), (Request, HttpError)> {
        let (options, ik, name) = match self.options(url) {
            Ok(o) => o,
            Err(e) => return Err((request, e)),
        };
        if let Some(len) = request.body_length()
            && len > self.max_upload
        {
            let msg = format!("the upload is {len} bytes; the limit is {} (see --max-upload-mb)", self.max_upload);
            return Err((request, HttpError(413, msg)));
        }
        let mut wav = Vec::new();
        let read = request.as_reader().take(self.max_upload as u64 + 1).read_to_end(&mut wav);
        if let Err(e) = read {
            return Err((request, bad(format!("reading the upload: {e}"))));
        }
        if wav.len() > self.max_upload {
            let msg = format!("the upload exceeds the limit of {} bytes (see --max-upload-mb)", self.max_upload);
            return Err((request, HttpError(413, msg)));
        }
        match self.generate_from(&wav, options, ik, &name, ctx) {
            Ok(v) => Ok((request, v)),
            Err(e) => Err((request, e)),
        }
    }

    /// The uploaded WAV as speech, checked against the length limits.
    fn upload_speech(&self, wav: &[u8]) -> Result<(Speech, f64), HttpError> {
        let audio = ug_audio::decode_wav(wav.to_vec(), Path::new("the upload")).map_err(|e| bad(e.to_string()))?;
        let seconds = audio.duration();
        if seconds > self.max_seconds {
            return Err(bad(format!(
                "the speech is {seconds:.1} s long; the limit is {} s (see --max-seconds)",
                self.max_seconds
            )));
        }
        if seconds < 0.1 {
            return Err(bad(format!("the speech is only {seconds:.3} s long")));
        }
        let samples = ug_audio::to_16k(&audio).map_err(|e| bad(e.to_string()))?;
        Ok((Speech { samples }, seconds))
    }

    fn generate_from(
        &mut self,
        wav: &[u8],
        options: GenerateOptions,
        ik: bool,
        name: &str,
        ctx: &Context,
    ) -> Result<serde_json::Value, HttpError> {
        let (speech, seconds) = self.upload_speech(wav)?;
        let clock = std::time::Instant::now();
        let mut options = options;
        match &self.wavlm {
            // A compat run featurises each window's own speech, as the reference does.
            Some(w) if self.generator.run().is_compat() => {
                options.window_wavlm = Some(ug_generate::diffusion::WindowWavlm(w.clone()));
            }
            Some(w) => {
                let (f, _) =
                    w.features(&speech.samples, &self.feature_cache).map_err(|e| HttpError(500, e.to_string()))?;
                options.audio_features = Some(std::sync::Arc::new(f));
            }
            None => {}
        }
        let skeleton = self.generator.skeleton_names()[options.skeleton].to_string();
        let request =
            GenerateRequest { ik_profile: ctx.profiles.get(&skeleton).cloned(), options, layout: Layout::Virtual, ik };
        let output =
            self.generator.generate(&speech, &request, &|_, _| {}).map_err(|e| HttpError(500, e.to_string()))?;
        let skating =
            output.ik.as_ref().map(|r| [super::ik::skating(&r.before).speed, super::ik::skating(&output.motion).speed]);
        let bvh = output.bvh().map_err(|e| HttpError(500, e.to_string()))?;
        let motion = output.motion;
        let id = self.next_id;
        self.next_id += 1;
        let file = format!("unigesture-{id}-{name}.bvh");
        self.results.push_back(Stored { id, bvh, wav: wav.to_vec(), name: file.clone() });
        while self.results.len() > KEEP {
            self.results.pop_front();
        }
        Ok(json!({
            "id": id,
            "frames": motion.frames(),
            "fps": motion.fps(),
            "seconds": seconds,
            "elapsed": clock.elapsed().as_secs_f64(),
            "name": file,
            "skeleton": skeleton,
            "bvh": format!("/api/result/{id}.bvh"),
            "audio": format!("/api/result/{id}.wav"),
            "foot_skating": skating,
        }))
    }

    fn result(&self, request: Request, tail: &str, url: &str) -> u16 {
        let (id, ext) = tail.split_once('.').unwrap_or((tail, ""));
        let stored = id.parse::<u64>().ok().filter(|_| id.bytes().all(|b| b.is_ascii_digit()));
        let Some(stored) = stored.and_then(|id| self.results.iter().find(|r| r.id == id)) else {
            return respond(request, 404, "text/plain", b"no such result (the newest 16 are kept)".to_vec(), &[]);
        };
        let download = query(url).iter().any(|(k, v)| k == "download" && v == "1");
        match ext {
            "bvh" => {
                let extra: Vec<(&str, String)> = if download {
                    vec![("Content-Disposition", format!("attachment; filename=\"{}\"", stored.name))]
                } else {
                    Vec::new()
                };
                respond(request, 200, "text/plain; charset=utf-8", stored.bvh.clone(), &extra)
            }
            "wav" => respond(request, 200, "audio/wav", stored.wav.clone(), &[]),
            _ => respond(request, 404, "text/plain", b"results are .bvh or .wav".to_vec(), &[]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn query_strings_are_decoded() {
        let q = query("/api/generate?style=Happy&style_to=&gamma=1.5&x=a%20b+c&bad=%zz&end=%4");
        assert_eq!(q[0], ("style".into(), "Happy".into()));
        assert_eq!(q[1], ("style_to".into(), String::new()));
        assert_eq!(q[3], ("x".into(), "a b c".into()));
        assert_eq!(q[4], ("bad".into(), "%zz".into()));
        assert_eq!(q[5], ("end".into(), "%4".into()));
        assert!(query("/").is_empty());
    }
}

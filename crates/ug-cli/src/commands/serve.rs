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
//! Each connection has its own thread (at most [`MAX_CONNECTIONS`]; beyond them the answer is
//! 503), which answers pages, information and results at once, also while a generation runs.
//! Generations and live sessions go to the one thread that owns the model, through a queue of
//! `--queue` places: when it is full the answer is 503 with `Retry-After`. Request heads are
//! capped (431), slow clients time out (408, `--client-timeout`), uploads are capped before they
//! are read (413), results live in memory (the newest [`KEEP`]), and nothing a client sends is
//! ever used as a file path: results are named by a server-side counter.

use std::collections::VecDeque;
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc::{SyncSender, TrySendError};
use std::time::Duration;

use anyhow::Context as _;
use clap::Args;
use serde_json::json;
use ug_data::Style;
use ug_generate::diffusion::GenerateOptions;
use ug_generate::stream::{StreamConfig, Streamer};
use ug_generate::{Generator, Layout, Request as GenerateRequest, Speech};
use ug_models::diffusion::Sampler;

use super::Context;
use super::FeatureArgs;
use super::http::{self, Head, Limits, Refusal, query};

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
    /// Generations (and live sessions) that may wait while one runs; more are answered 503
    /// with Retry-After.
    #[arg(long, default_value_t = 2, value_name = "N")]
    pub queue: usize,
    /// Seconds a client has to send a request's head, and again its body, before the answer
    /// is 408; also how long a live session waits for audio.
    #[arg(long, default_value_t = 10.0, value_name = "S")]
    pub client_timeout: f64,
    /// For a run trained on WavLM features: the same checkpoint.
    #[command(flatten)]
    pub features: FeatureArgs,
}

/// Results kept for download.
const KEEP: usize = 16;

/// Connections served at once; more are answered 503 at once.
pub const MAX_CONNECTIONS: usize = 64;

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

/// What every connection's thread reads.
struct Shared {
    model: String,
    skeletons: Vec<String>,
    has_vq: bool,
    max_upload: usize,
    max_seconds: f64,
    limits: Limits,
    results: Mutex<Results>,
    /// (name, bvh, wav) the page opens with.
    initial: Option<(String, Vec<u8>, Option<Vec<u8>>)>,
}

#[derive(Default)]
struct Results {
    kept: VecDeque<Stored>,
    next_id: u64,
}

/// The thread that owns the model.
struct Worker<'a> {
    generator: Generator,
    shared: &'a Shared,
    /// WavLM features for runs trained on them.
    wavlm: Option<std::sync::Arc<ug_generate::features::WavLmFeatures>>,
    feature_cache: std::path::PathBuf,
}

/// Work for the model's thread.
enum Job {
    /// `POST /api/generate`: the query, the uploaded WAV, and where the answer goes.
    Generate {
        url: String,
        wav: Vec<u8>,
        speech: (Speech, f64),
        reply: std::sync::mpsc::Sender<(u16, serde_json::Value)>,
    },
    /// `GET /api/live` with its WebSocket key, on the connection.
    Live { url: String, key: String, stream: TcpStream },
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
    anyhow::ensure!(
        args.client_timeout.is_finite() && args.client_timeout > 0.0,
        "--client-timeout must be a positive number of seconds"
    );
    let listener = TcpListener::bind((args.host.as_str(), args.port))
        .map_err(|e| anyhow::anyhow!("cannot listen on {}:{}: {e}", args.host, args.port))?;
    let addr = listener.local_addr().context("the server has no address")?;
    let shared = Shared {
        model: match &args.run {
            Some(p) => p.display().to_string(),
            None => "the embedded demo model".to_string(),
        },
        skeletons: generator.skeleton_names().iter().map(|s| s.to_string()).collect(),
        has_vq: generator.run().vq.is_some(),
        max_upload: (args.max_upload_mb * 1e6) as usize,
        max_seconds: args.max_seconds,
        limits: Limits { timeout: Duration::from_secs_f64(args.client_timeout), ..Limits::default() },
        results: Mutex::new(Results { kept: VecDeque::new(), next_id: 1 }),
        initial,
    };
    let mut worker = Worker { generator, shared: &shared, wavlm, feature_cache: feature_cache.path().to_path_buf() };
    let (jobs, queue) = std::sync::mpsc::sync_channel::<Job>(args.queue);
    let active = AtomicUsize::new(0);
    // The first stdout line is the address (tests and scripts read it).
    println!("unigesture viewer on http://{addr}/ (Ctrl-C to stop)");
    use std::io::Write as _;
    std::io::stdout().flush()?;
    std::thread::scope(|scope| {
        scope.spawn(|| {
            for job in queue {
                worker.run(job, ctx);
            }
        });
        for stream in listener.incoming() {
            let Ok(mut stream) = stream else { continue };
            if active.fetch_add(1, Ordering::SeqCst) >= MAX_CONNECTIONS {
                active.fetch_sub(1, Ordering::SeqCst);
                let busy = json!({ "error": "the server is busy; try again shortly" }).to_string();
                http::respond(&mut stream, 503, "application/json", busy.as_bytes(), &[("Retry-After", "1".into())]);
                continue;
            }
            let (shared, jobs, active) = (&shared, jobs.clone(), &active);
            scope.spawn(move || {
                connection(stream, shared, &jobs);
                active.fetch_sub(1, Ordering::SeqCst);
            });
        }
    });
    Ok(ExitCode::SUCCESS)
}

/// Serves one connection: reads its request within the limits and answers it, or passes it to
/// the model's thread.
fn connection(mut stream: TcpStream, shared: &Shared, jobs: &SyncSender<Job>) {
    let clock = std::time::Instant::now();
    let head = match http::read_head(&mut stream, &shared.limits) {
        Ok(h) => h,
        Err(Refusal(status, msg)) => {
            if let Some(status) = status {
                respond_json(&mut stream, status, json!({ "error": msg }));
            }
            tracing::info!("refused a request: {msg}");
            return;
        }
    };
    let status = handle(&mut stream, &head, shared, jobs);
    tracing::info!("{} {} → {status} in {:.0} ms", head.method, head.url, clock.elapsed().as_secs_f64() * 1e3);
}

fn respond(stream: &mut TcpStream, status: u16, content_type: &str, body: &[u8], extra: &[(&str, String)]) -> u16 {
    http::respond(stream, status, content_type, body, extra);
    status
}

fn respond_json(stream: &mut TcpStream, status: u16, value: serde_json::Value) -> u16 {
    respond(stream, status, "application/json", value.to_string().as_bytes(), &[])
}

/// The answer when the model's thread has ended.
fn stopped(stream: &mut TcpStream) -> u16 {
    respond_json(stream, 500, json!({ "error": "the generator stopped" }))
}

/// The answer while the model's queue is full.
fn busy(stream: &mut TcpStream) -> u16 {
    let msg = json!({ "error": "the generator is busy with other requests; try again shortly" });
    respond(stream, 503, "application/json", msg.to_string().as_bytes(), &[("Retry-After", "5".into())])
}

fn handle(stream: &mut TcpStream, head: &Head, shared: &Shared, jobs: &SyncSender<Job>) -> u16 {
    let url = head.url.as_str();
    let path = head.path();
    let method = head.method.as_str();
    if let Some((_, kind, body)) = ASSETS.iter().find(|(p, _, _)| *p == path || (path == "/index.html" && *p == "/")) {
        return match method {
            "GET" => respond(stream, 200, kind, body, &[]),
            "HEAD" => respond(stream, 200, kind, b"", &[]),
            _ => respond(stream, 405, "text/plain", b"GET only", &[]),
        };
    }
    match (method, path) {
        ("GET", "/api/info") => respond_json(stream, 200, shared.info()),
        ("POST", "/api/generate") => {
            let wav = match http::read_body(stream, head, shared.max_upload, &shared.limits) {
                Ok(b) => b,
                Err(Refusal(Some(status), msg)) => return respond_json(stream, status, json!({ "error": msg })),
                Err(Refusal(None, _)) => return 499,
            };
            // Decoded here, so a bad upload never waits for the model.
            let speech = match shared.upload_speech(&wav) {
                Ok(s) => s,
                Err(HttpError(status, msg)) => return respond_json(stream, status, json!({ "error": msg })),
            };
            let (reply, answer) = std::sync::mpsc::channel();
            match jobs.try_send(Job::Generate { url: url.to_string(), wav, speech, reply }) {
                Ok(()) => match answer.recv() {
                    Ok((status, value)) => respond_json(stream, status, value),
                    Err(_) => stopped(stream),
                },
                Err(TrySendError::Full(_)) => busy(stream),
                Err(TrySendError::Disconnected(_)) => stopped(stream),
            }
        }
        ("GET", p) if p.starts_with("/api/result/") => shared.result(stream, &p["/api/result/".len()..], url),
        ("GET", "/api/initial.bvh") => match &shared.initial {
            Some((_, bvh, _)) => respond(stream, 200, "text/plain; charset=utf-8", bvh, &[]),
            None => respond(stream, 404, "text/plain", b"no initial file", &[]),
        },
        ("GET", "/api/initial.wav") => match shared.initial.as_ref().and_then(|i| i.2.as_ref()) {
            Some(wav) => respond(stream, 200, "audio/wav", wav, &[]),
            None => respond(stream, 404, "text/plain", b"no initial audio", &[]),
        },
        ("GET", "/api/live") => {
            let upgrade = head.header("Upgrade").is_some_and(|v| v.eq_ignore_ascii_case("websocket"));
            let Some(key) = head.header("Sec-WebSocket-Key").filter(|_| upgrade) else {
                return respond(
                    stream,
                    426,
                    "text/plain",
                    b"Live mode needs a WebSocket connection",
                    &[("Upgrade", "websocket".to_string())],
                );
            };
            let Ok(conn) = stream.try_clone() else { return 500 };
            match jobs.try_send(Job::Live { url: url.to_string(), key: key.to_string(), stream: conn }) {
                Ok(()) => 101,
                Err(TrySendError::Full(_)) => busy(stream),
                Err(TrySendError::Disconnected(_)) => stopped(stream),
            }
        }
        ("GET", "/favicon.ico") => respond(stream, 204, "text/plain", b"", &[]),
        _ => respond(stream, 404, "text/plain", format!("not found: {path}").as_bytes(), &[]),
    }
}

impl Worker<'_> {
    fn run(&mut self, job: Job, ctx: &Context) {
        match job {
            Job::Generate { url, wav, speech, reply } => {
                let answer = match self
                    .options(&url)
                    .and_then(|(o, ik, name)| self.generate_from(&wav, speech, o, ik, &name, ctx))
                {
                    Ok(v) => (200, v),
                    Err(HttpError(status, msg)) => (status, json!({ "error": msg })),
                };
                let _ = reply.send(answer);
            }
            Job::Live { url, key, mut stream } => {
                let _ = self.live(&mut stream, &url, &key);
            }
        }
    }

    /// `GET /api/live`, a WebSocket: the page's microphone in (binary messages of 32-bit float
    /// mono samples at `rate` Hz; the text message `end` or a close ends the speech), motion out
    /// as it is made (`unigesture stream`'s JSON: a `skeleton` message, then `frames` messages of
    /// frame objects, then `end`). The query takes `skeleton`, `style`, `seed`, `rate` and
    /// `lookahead`. One session runs at a time, on the thread that owns the model.
    fn live(&mut self, stream: &mut TcpStream, url: &str, key: &str) -> u16 {
        let (options, config, rate) = match self.live_options(url) {
            Ok(v) => v,
            Err(HttpError(status, msg)) => return respond_json(stream, status, json!({ "error": msg })),
        };
        if http::accept_websocket(stream, key).is_err() {
            return 499;
        }
        // A page that stops sending audio for this long has gone away.
        let _ = stream.set_read_timeout(Some(self.shared.limits.timeout.max(Duration::from_secs(30))));
        let _ = stream.set_write_timeout(Some(Duration::from_secs(30)));
        let Ok(socket) = stream.try_clone() else { return 500 };
        let limits = tungstenite::protocol::WebSocketConfig::default()
            .max_message_size(Some(1 << 20))
            .max_frame_size(Some(1 << 20));
        let mut ws = tungstenite::WebSocket::from_raw_socket(socket, tungstenite::protocol::Role::Server, Some(limits));
        if let Err(e) = self.live_session(&mut ws, options, config, rate) {
            // A page that went away ends its session; anything else is reported to it.
            if let Some(tungstenite::Error::Io(io)) = e.downcast_ref::<tungstenite::Error>()
                && matches!(
                    io.kind(),
                    std::io::ErrorKind::BrokenPipe
                        | std::io::ErrorKind::ConnectionReset
                        | std::io::ErrorKind::WouldBlock
                        | std::io::ErrorKind::TimedOut
                )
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

    /// The options of a live session: [`Worker::options`]'s, `rate` (the page's sample rate) and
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
        ws: &mut tungstenite::WebSocket<TcpStream>,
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
        let name = format!("{}-{}", self.shared.skeletons[o.skeleton], o.style.name().to_ascii_lowercase());
        Ok((o, ik, name))
    }

    fn generate_from(
        &mut self,
        wav: &[u8],
        (speech, seconds): (Speech, f64),
        options: GenerateOptions,
        ik: bool,
        name: &str,
        ctx: &Context,
    ) -> Result<serde_json::Value, HttpError> {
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
        let (id, file) = {
            let mut results = self.shared.results.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            let id = results.next_id;
            results.next_id += 1;
            let file = format!("unigesture-{id}-{name}.bvh");
            results.kept.push_back(Stored { id, bvh, wav: wav.to_vec(), name: file.clone() });
            while results.kept.len() > KEEP {
                results.kept.pop_front();
            }
            (id, file)
        };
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
}

impl Shared {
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

    fn info(&self) -> serde_json::Value {
        let initial = self.initial.as_ref().map(|(name, _, wav)| {
            json!({ "name": name, "bvh": "/api/initial.bvh", "audio": wav.as_ref().map(|_| "/api/initial.wav") })
        });
        json!({
            "model": self.model,
            "skeletons": self.skeletons,
            "styles": Style::ALL.map(|s| s.name()),
            "defaults": { "style": "Neutral", "gamma": 1.0, "seed": 123456, "steps": 50 },
            "steps": [10, 20, 25, 40, 50, 100, 125, 200, 250, 500, 1000],
            "max_upload_bytes": self.max_upload,
            "max_seconds": self.max_seconds,
            "has_vq": self.has_vq,
            "initial": initial,
        })
    }

    fn result(&self, stream: &mut TcpStream, tail: &str, url: &str) -> u16 {
        let (id, ext) = tail.split_once('.').unwrap_or((tail, ""));
        let id = id.parse::<u64>().ok().filter(|_| id.bytes().all(|b| b.is_ascii_digit()));
        let found = {
            let results = self.results.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            id.and_then(|id| results.kept.iter().find(|r| r.id == id))
                .map(|r| (r.name.clone(), if ext == "wav" { r.wav.clone() } else { r.bvh.clone() }))
        };
        let Some((name, bytes)) = found else {
            return respond(stream, 404, "text/plain", b"no such result (the newest 16 are kept)", &[]);
        };
        let download = query(url).iter().any(|(k, v)| k == "download" && v == "1");
        match ext {
            "bvh" => {
                let extra: Vec<(&str, String)> = if download {
                    vec![("Content-Disposition", format!("attachment; filename=\"{name}\""))]
                } else {
                    Vec::new()
                };
                respond(stream, 200, "text/plain; charset=utf-8", &bytes, &extra)
            }
            "wav" => respond(stream, 200, "audio/wav", &bytes, &[]),
            _ => respond(stream, 404, "text/plain", b"results are .bvh or .wav", &[]),
        }
    }
}

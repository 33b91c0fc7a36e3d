//! Where a recording goes: the native viewer (`--spawn`), an .rrd file (`--save`), or a
//! gRPC server with the web viewer, both on 127.0.0.1 (`--serve`).

use std::path::PathBuf;

use rerun::RecordingStream;
use rerun::blueprint::Blueprint;

use crate::ViewerError;

/// The version of the viewer this crate logs for.
pub const RERUN_VERSION: &str = "0.36.3";

/// A recording's destination.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    /// Spawn the native viewer found on PATH (`rerun`).
    Spawn,
    /// Write an .rrd file.
    Save(PathBuf),
    /// Serve over gRPC and host the web viewer, on 127.0.0.1.
    Serve {
        /// gRPC port.
        grpc_port: u16,
        /// Web viewer port.
        web_port: u16,
    },
}

/// An open recording; [`Recording::finish`] completes it.
pub struct Recording {
    /// The stream to log to.
    pub rec: RecordingStream,
    sink: Sink,
}

/// Opens a recording named `name` of application `app` with `blueprint`.
pub fn open(
    app: &'static str,
    name: &str,
    blueprint: Blueprint,
    sink: &Sink,
) -> Result<Recording, ViewerError> {
    let builder = rerun::RecordingStreamBuilder::new(app)
        .recording_name(name)
        .send_properties(false)
        .with_blueprint(blueprint);
    let rec = match sink {
        Sink::Spawn => builder.spawn().map_err(|e| match e {
            rerun::RecordingStreamError::SpawnViewer(_) => ViewerError::NoViewer(format!(
                "{e}\nInstall the matching viewer with `pip install rerun-sdk=={RERUN_VERSION}` (it puts `rerun` on PATH), or use --save FILE.rrd / --serve"
            )),
            other => ViewerError::Rerun(other),
        })?,
        Sink::Save(path) => builder.save(path).map_err(|e| ViewerError::File {
            path: path.clone(),
            problem: e.to_string(),
        })?,
        Sink::Serve { grpc_port, .. } => builder
            .serve_grpc_opts("127.0.0.1", *grpc_port, rerun::ServerOptions::default())?,
    };
    Ok(Recording {
        rec,
        sink: sink.clone(),
    })
}

impl Recording {
    /// Flushes the recording. A saved file is closed (its footer written); a served
    /// recording keeps serving, with the web viewer, until the process is stopped.
    pub fn finish(self) -> Result<(), ViewerError> {
        self.rec.flush_blocking()?;
        match self.sink {
            Sink::Serve {
                grpc_port,
                web_port,
            } => {
                let server = rerun::serve_web_viewer(rerun::web_viewer::WebViewerConfig {
                    bind_ip: "127.0.0.1".into(),
                    web_port: web_port.into(),
                    connect_to: vec![format!("rerun+http://127.0.0.1:{grpc_port}/proxy")],
                    open_browser: false,
                    ..Default::default()
                })
                .map_err(|e| ViewerError::WebViewer(Box::new(e)))?;
                eprintln!(
                    "serving: open {}?url=rerun%2Bhttp://127.0.0.1:{grpc_port}/proxy in a browser, or `rerun --connect rerun+http://127.0.0.1:{grpc_port}/proxy`; stop with Ctrl-C",
                    server.server_url()
                );
                server.block();
            }
            Sink::Save(_) | Sink::Spawn => self.rec.disconnect(),
        }
        Ok(())
    }
}

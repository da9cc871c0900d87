#pragma once
// `matbench serve [--bind 127.0.0.1] [--port 8080] [--db var/matbench.db] [--rig sim]
//                 [--web DIR] [--help]`
// Hosts the control loop, the REST API under /api/v1, the WebSocket live stream at
// /api/v1/live and the web UI's static files; records every run in the SQLite run store.
// Prints "listening on http://ADDR:PORT" (flushed) once it accepts connections; --port 0 picks
// a free port. Stops cleanly on SIGINT/SIGTERM (an active run is e-stopped and recorded as
// aborted, reason "server shutdown").

namespace matbench {

//! argv[0] is the program name; a leading "serve" argument is skipped, so both
//! serve_main(argc, argv) and serve_main(argc - 1, argv + 1) work from main().
//! Returns the process exit code (0 after a clean shutdown or --help, 2 on bad arguments,
//! 1 when the database or the socket cannot be opened).
int serve_main(int argc, char** argv);

}  // namespace matbench

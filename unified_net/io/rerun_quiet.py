"""Imported before rerun (side effect only; rerun reads RUST_LOG when it loads): rerun's own log
lines about a failed file write are silenced, because the writers here report that failure as
one error line naming the path and the free space (a full disk printed two ERROR lines and a
WARN line from rerun's Rust side around ours). Its other messages keep rerun's default level;
a RUST_LOG the user set is kept."""

import os

os.environ.setdefault("RUST_LOG", "warn,re_log_encoding::rrd=off,re_sdk::recording_stream=off")

"""`stewart-host serve`: a controller that holds the platform in closed loop and takes
commands from local clients (docs/serve.md).

Two processes: the control process (controller.py: the rig session, the 200 Hz loop, a
Timeline of checked moves) and a web process (web.py: uvicorn serving api.py's FastAPI app
and the dashboard in static/, planning and checking moves, frames and reachability with
planner.py). They talk over two multiprocessing queues that the control process polls
without blocking (channel.py), so no web request ever delays a SYNC."""

"""What the commands share: exit codes, bad input, the registry, ``KEY=VALUE`` options, tree loading, object sets, executors."""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml

EXIT_OK, EXIT_FAILED, EXIT_BAD_INPUT, EXIT_INTERRUPTED = 0, 1, 2, 130
#: The exit code after SIGTERM (128 + 15, as a shell reports a process the signal ended).
EXIT_TERMINATED = 143
#: Ticks per second of the cell's clock when a tree runs in the simulated cell.
SIM_TICK_RATE = 25.0


class BadInput(Exception):
    """A problem with the command line or its files; printed, exit code 2 (control characters of the user's strings
    in it escaped, so that the message cannot drive the terminal)."""

    def __str__(self) -> str:
        lines = super().__str__().split("\n")  # a message of several located problems keeps one per line
        return "\n".join(line if line.isprintable() else "".join(c if c.isprintable() else repr(c)[1:-1] for c in line) for line in lines)


#: The exit code when the output's reader went away (128 + 13, as a shell reports a process that SIGPIPE ended).
EXIT_CLOSED_OUTPUT = 141


def internal_error(exc: BaseException) -> int:
    """The last resort of ``main``: an exception that is not bad input is a bug; one line on stderr (the traceback with
    ``BT_GRASP_DEBUG=1``), exit 1."""
    if os.environ.get("BT_GRASP_DEBUG", "") not in ("", "0"):
        import traceback

        traceback.print_exception(type(exc), exc, exc.__traceback__, file=sys.stderr)
    message = " ".join(str(exc).split())
    if len(message) > 500:
        message = message[:497] + "..."
    try:
        print(f"bt-grasp: internal error: {type(exc).__name__}: {message} (this is a bug; set BT_GRASP_DEBUG=1 for the traceback)",
              file=sys.stderr)
    except (OSError, ValueError):  # stderr closed too: the exit code says it
        pass
    return EXIT_FAILED


def closed_output(exc: BrokenPipeError) -> int:
    """Standard output was closed by its reader (``bt-grasp behaviours | head -1``): stop quietly, exit 141.  A broken
    pipe elsewhere (a device's socket) is not this: it goes to :func:`internal_error`."""
    if not _stdout_closed():
        return internal_error(exc)
    try:  # what is left in the buffer must not be written again at exit (Python would say so on stderr)
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError, AttributeError):  # (io.UnsupportedOperation is both of the first two)
        pass
    return EXIT_CLOSED_OUTPUT


def _stdout_closed() -> bool:
    """Whether standard output's reader has gone: a flush says so, or (once a failed write has dropped the buffer) the
    pipe's write end polls as an error."""
    try:
        sys.stdout.flush()
    except (BrokenPipeError, ValueError):
        return True
    try:
        import select

        poll = select.poll()
        poll.register(sys.stdout.fileno(), select.POLLOUT)
        return any(events & (select.POLLERR | select.POLLHUP) for _, events in poll.poll(0))
    except (OSError, ValueError, AttributeError):
        return False


# ------------------------------------------------------------------ numbers

def number(kind: type = float, *, min: float | None = None, max: float | None = None, above: float | None = None) -> Callable[[str], Any]:
    """An argparse ``type=`` for a number that must be finite (a float) or whole (an int) and within a range.

    ``min`` and ``max`` are inclusive bounds, ``above`` an exclusive lower one.  argparse puts the option's name in front
    of the message (``argument --tick-rate: must be a finite number above 0, got 'nan'``), and exits 2.
    """
    noun = "a whole number" if kind is int else "a finite number"

    def show(x: float) -> str:
        return str(int(x)) if float(x).is_integer() and abs(x) < 1e15 else f"{x:g}"

    if above is not None:
        parts = [f"above {show(above)}"] + ([f"and at most {show(max)}"] if max is not None else [])
    elif min is not None and max is not None:
        parts = [f"from {show(min)} to {show(max)}"]
    elif min is not None:
        parts = [f"of at least {show(min)}"]
    elif max is not None:
        parts = [f"of at most {show(max)}"]
    else:
        parts = []
    wanted = " ".join([noun, *parts])

    def parse(text: str) -> Any:
        try:
            value = int(text, 10) if kind is int else float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}") from None
        if isinstance(value, float) and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}")
        if (above is not None and not value > above) or (min is not None and value < min) or (max is not None and value > max):
            raise argparse.ArgumentTypeError(f"must be {wanted}, got {text!r}")
        return value

    parse.__name__ = wanted  # what argparse would name it in its own messages
    return parse


#: A seed: whole, from 0 to 2**32 - 1 (what numpy, torch and pybullet all take).
SEED = number(int, min=0, max=2**32 - 1)
#: Seconds, or a rate: finite and above 0.
POSITIVE = number(float, above=0)
#: A count of at least one.
COUNT = number(int, min=1)
#: A count that may be 0.
COUNT0 = number(int, min=0)
#: A fraction: 0 to 1.
FRACTION = number(float, min=0, max=1)
#: Ticks per second: 0.01 (a tick every 100 s) to 1000 (a tree is not ticked faster than a real cell's 125 Hz servo loop by much).
TICK_RATE = number(float, min=0.01, max=1000)


def require(condition: bool, message: str) -> None:
    """Raise :class:`BadInput` with ``message`` unless ``condition``."""
    if not condition:
        raise BadInput(message)


# ------------------------------------------------------------------ paths

def _path_checked(check: Callable[..., Path]) -> Callable[..., Path]:
    """``check(path, option, ...)``, an operating system's refusal (a name too long, a loop of links) said as bad input."""
    import functools

    @functools.wraps(check)
    def checked(path: str, option: str = "--out", *args: Any, **kwargs: Any) -> Path:
        try:
            return check(path, option, *args, **kwargs)
        except OSError as exc:
            raise BadInput(f"{option} '{path}': {exc.strerror or type(exc).__name__}") from None

    return checked


def _nearest_existing(path: Path) -> Path:
    for candidate in (path, *path.parents):
        if os.path.lexists(candidate):
            return candidate
    return Path(".")


def _can_create_in(folder: Path) -> str | None:
    """Why a file cannot be created in ``folder`` (an existing folder), or None: tried, not guessed (root may write anywhere but /proc)."""
    try:
        fd, name = tempfile.mkstemp(dir=folder, prefix=".bt-grasp-probe-")
    except OSError as exc:
        return exc.strerror or type(exc).__name__
    os.close(fd)
    os.unlink(name)
    return None


def _creatable(path: Path, option: str, what: str) -> None:
    """``path`` does not exist: its nearest existing ancestor must be a folder that we can write in."""
    ancestor = _nearest_existing(path.parent if str(path.parent) else Path("."))
    if not ancestor.is_dir():
        raise BadInput(f"{option} '{path}': '{ancestor}' is {'a file' if ancestor.is_file() else 'not a folder'}, so no {what} can be made under it")
    why = _can_create_in(ancestor)
    if why is not None:
        raise BadInput(f"{option} '{path}': cannot write in '{ancestor}' ({why})")


def _output_file(path: str, option: str, inputs: Sequence[str | Path] = ()) -> Path:
    """Check, before any work, that ``path`` can be written as a file (``--log``, a weights file): not a folder, not
    under a file, in a place we can write, and none of the command's ``inputs``.  Nothing is created or truncated."""
    if not path or not path.strip():
        raise BadInput(f"{option}: an empty path")
    p = Path(path)
    if p.is_dir():
        raise BadInput(f"{option} '{path}' is a folder, not a file")
    for source in inputs:
        try:
            if p.exists() and Path(source).exists() and os.path.samefile(p, source):
                raise BadInput(f"{option} '{path}' is one of the command's input files: it would be overwritten")
        except OSError:
            pass
    if os.path.lexists(p):
        import stat

        try:
            mode = p.stat().st_mode
        except OSError as exc:  # a link to nowhere, a loop of links
            raise BadInput(f"{option} '{path}': cannot write it ({exc.strerror or type(exc).__name__})") from None
        if not (stat.S_ISREG(mode) or stat.S_ISCHR(mode)):  # a pipe would block the probe; /dev/null is fine
            raise BadInput(f"{option} '{path}' is not a regular file (a pipe or a socket)")
        try:
            with p.open("ab"):
                pass
        except OSError as exc:
            raise BadInput(f"{option} '{path}': cannot write it ({exc.strerror or type(exc).__name__})") from None
        return p
    _creatable(p, option, "file")
    return p


def _output_folder(path: str, option: str = "--out") -> Path:
    """Check, before any work, that ``path`` is (or can be made) a folder we can write in.  Nothing is created."""
    if not path or not path.strip():
        raise BadInput(f"{option}: an empty path")
    p = Path(path)
    if os.path.lexists(p):
        if not p.is_dir():
            raise BadInput(f"{option} '{path}' is {'a file' if p.is_file() else 'not a folder'}, not a folder")
        why = _can_create_in(p)
        if why is not None:
            raise BadInput(f"{option} '{path}': cannot write in it ({why})")
        return p
    _creatable(p, option, "folder")
    return p


def _input_folder(path: str, option: str) -> Path:
    """A folder the command reads: it must exist and be a folder."""
    p = Path(path)
    if not path:
        raise BadInput(f"{option}: an empty path")
    if not os.path.lexists(p) or not p.exists():
        raise BadInput(f"{option} '{path}' not found")
    if not p.is_dir():
        raise BadInput(f"{option} '{path}' is a file, not a folder")
    return p


def _input_file(path: str, option: str) -> Path:
    """A file the command reads: it must exist and be a regular file."""
    p = Path(path)
    if not path:
        raise BadInput(f"{option}: an empty path")
    if not p.exists():
        raise BadInput(f"{option} '{path}' not found")
    if p.is_dir():
        raise BadInput(f"{option} '{path}' is a folder, not a file")
    if not p.is_file():
        raise BadInput(f"{option} '{path}' is not a regular file")
    return p


def registry() -> Any:
    """The registry trees are loaded with: bt-grasp's behaviours and those of the plugins (installed entry points, ``--plugin``,
    ``BT_GRASP_PLUGINS``); a plugin that cannot be loaded is bad input."""
    from behaviours import default_registry
    from bt_grasp.tree.registry import PluginError

    try:
        return default_registry()
    except PluginError as exc:
        raise BadInput(str(exc)) from None


#: The commands that load trees or list behaviours: each takes ``--plugin`` (those not in this version are skipped).
PLUGIN_COMMANDS = ("run", "validate", "show", "behaviours", "bench", "scenario", "export", "import")


def plugin_options(sub: Any) -> None:
    """Add ``--plugin MODULE`` (repeatable) to each of :data:`PLUGIN_COMMANDS` among the subparsers ``sub`` holds."""
    for name in PLUGIN_COMMANDS:
        if name in sub.choices:
            sub.choices[name].add_argument(
                "--plugin", action="append", default=[], metavar="MODULE[:FUNCTION]",
                help="load a plugin: a module whose register(registry) adds behaviours and grasp planners (repeatable; installed "
                     "plugins of the 'bt_grasp.behaviours' entry-point group and the modules of BT_GRASP_PLUGINS are always loaded)")


@contextmanager
def plugins_named(modules: Sequence[str]) -> Iterator[None]:
    """While the block runs, ``modules`` are plugins of every default registry, this process' and its workers' (through
    ``BT_GRASP_PLUGINS``, which spawned workers inherit; Ray workers get it from :func:`executor`'s initializer)."""
    from bt_grasp.tree.registry import PLUGINS_ENV

    previous = os.environ.get(PLUGINS_ENV)
    for module in modules:
        if not module.strip() or "," in module:
            raise BadInput(f"--plugin {module!r}: give one MODULE or MODULE:FUNCTION (a dotted Python name) per --plugin")
    if modules:
        os.environ[PLUGINS_ENV] = ",".join([*([previous] if previous else []), *modules])
    try:
        yield
    finally:
        if previous is None:
            os.environ.pop(PLUGINS_ENV, None)
        else:
            os.environ[PLUGINS_ENV] = previous


def _plugin_roots() -> tuple[str, ...]:
    """The folders the named plugins' modules were imported from (their ``sys.path`` entries), for workers to import them too."""
    from bt_grasp.tree.registry import named_plugins

    roots: list[str] = []
    for plugin in named_plugins():
        module_name = plugin.reference.partition(":")[0]
        module = sys.modules.get(module_name)
        file = getattr(module, "__file__", None)
        if not file:
            continue
        root = Path(file).resolve().parent
        for _ in range(module_name.count(".") + (Path(file).name == "__init__.py")):
            root = root.parent
        if str(root) not in roots:
            roots.append(str(root))
    return tuple(roots)


def start_worker(plugins: str, roots: tuple[str, ...], initializer: Callable[..., None] | None, initargs: tuple[Any, ...]) -> None:
    """A worker's start (a local process, or a Ray worker on any node): the driver's plugins (``BT_GRASP_PLUGINS``), importable
    from the folders the driver imported them from where those exist here, then ``initializer(*initargs)``."""
    from bt_grasp.tree.registry import PLUGINS_ENV

    os.environ[PLUGINS_ENV] = plugins
    sys.path.extend(root for root in roots if root not in sys.path and os.path.isdir(root))
    if initializer is not None:
        initializer(*initargs)


def assignments(items: Sequence[str], option: str) -> dict[str, Any]:
    """``KEY=VALUE`` pairs, values parsed as YAML scalars (``3`` is an int, ``true`` a bool)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key.strip():
            raise BadInput(f"{option} takes KEY=VALUE, got {item!r}")
        if key in out:
            raise BadInput(f"{option} {key}: given twice")
        try:
            _plain_yaml(raw, option, item)
            out[key] = yaml.safe_load(raw) if raw else ""
        except yaml.YAMLError as exc:
            raise BadInput(f"{option} {item!r}: value is not valid YAML: {' '.join(str(exc).split())}") from None
        except (RecursionError, ValueError, TypeError) as exc:
            raise BadInput(f"{option} {item!r}: value is not valid YAML: {exc}") from None
        if _has_nan(out[key]):
            raise BadInput(f"{option} {item!r}: a value may not hold NaN or infinity")
    return out


def _plain_yaml(raw: str, option: str, item: str) -> None:
    """A value on the command line is a plain YAML value: no anchors or aliases (an alias bomb would expand when the
    value is read), nested at most 20 deep."""
    depth = 0
    for token in yaml.scan(raw):
        if isinstance(token, (yaml.AnchorToken, yaml.AliasToken)):
            raise BadInput(f"{option} {item!r}: anchors and aliases (&, *) are not taken on the command line")
        if isinstance(token, (yaml.FlowSequenceStartToken, yaml.FlowMappingStartToken)):
            depth += 1
            if depth > 20:
                raise BadInput(f"{option} {item!r}: a value nested deeper than 20")
        elif isinstance(token, (yaml.FlowSequenceEndToken, yaml.FlowMappingEndToken)):
            depth -= 1


def _has_nan(value: Any, depth: int = 0) -> bool:
    if isinstance(value, float):
        return not math.isfinite(value)
    if depth > 50:
        return False
    if isinstance(value, dict):
        return any(_has_nan(v, depth + 1) for v in value.values())
    if isinstance(value, list):
        return any(_has_nan(v, depth + 1) for v in value)
    return False


def _kind(value: Any) -> str:
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "bool"
    if isinstance(value, (int, float)):
        return "number"
    if isinstance(value, str):
        return "text"
    if isinstance(value, (list, tuple)):
        return "list"
    if isinstance(value, dict):
        return "mapping"
    return type(value).__name__


def check_kinds(given: dict[str, Any], initial: dict[str, Any], option: str = "--set") -> None:
    """Values given for blackboard keys whose kind the file states (its initial value) must be of that kind."""
    for key, value in given.items():
        absolute = key if key.startswith("/") else f"/{key}"
        if absolute not in initial or initial[absolute] is None:
            continue
        want, got = _kind(initial[absolute]), _kind(value)
        if want != got:
            raise BadInput(f"{option} {key}={value!r}: the tree's {absolute} is {want} ({initial[absolute]!r}), got {got}")


def colour(choice: str, stream: Any) -> bool:
    if choice == "auto":
        return bool(getattr(stream, "isatty", lambda: False)())
    return choice == "always"


def tree_file(given: str) -> str:
    """The tree file a command's argument names: the file at that path when there is one (a file path wins), else the
    shipped tree of that name (``pick_tabletop``, ``subtrees/release``, see :mod:`bt_grasp.shipped`), else the path as
    given, for the loader to say what is wrong with it.

    Raises:
        TreeError: a bare name (no folder, no ``.yaml``) that neither a file nor a shipped tree has, with the closest
            shipped name.
    """
    from bt_grasp.shipped import shipped_tree, tree_names
    from bt_grasp.tree import TreeError
    from bt_grasp.tree.registry import suggest
    from bt_grasp.yamlsrc import Diagnostic

    if not given or os.path.lexists(given):
        return given
    shipped = shipped_tree(given)
    if shipped is not None:
        return str(shipped)
    if Path(given).suffix or Path(given).parent != Path("."):
        return given
    names = tree_names()
    shown = [n for n in names if "/" not in n] + sorted({n.split("/")[0] + "/..." for n in names if "/" in n})
    raise TreeError([Diagnostic(given, 0, 0, "", f"cannot read tree file '{given}': no such file, and no shipped tree of that name"
                                                 f"{suggest(given, names)} (shipped trees: {', '.join(shown)})")])


def load(path: str, args: argparse.Namespace | None = None) -> Any:
    """The tree of a file (or of a shipped tree's name, :func:`tree_file`), with the ``--param`` and ``--set`` values of
    ``args`` (if given); a ``--set`` value must be of the kind of the file's own initial value for that key."""
    from bt_grasp.tree import load_tree

    path = tree_file(path)
    if args is None:
        return load_tree(path, registry())
    params, values = assignments(args.param, "--param"), assignments(args.set, "--set")
    if values:
        check_kinds(values, load_tree(path, registry(), params=params).blackboard)
    return load_tree(path, registry(), params=params, blackboard=values)


def object_set(spec: str, seed: int = 0) -> Any:
    """``default`` (the six classes), ``random:N`` (pybullet_data's random objects) or a directory of meshes."""
    from hal.sim.objects import resolve_object_set as resolve

    if not spec:
        raise BadInput("--objects: an empty value (give 'default', 'random:N' or a folder of OBJ/STL meshes)")
    if spec.startswith("random:"):
        count = spec.split(":", 1)[1]
        if not count.isascii() or not count.isdigit() or int(count) < 1:
            raise BadInput(f"--objects {spec}: random:N takes N, a whole number of objects of at least 1, got {count!r}")
    try:
        return resolve(spec, seed)
    except (OSError, ValueError) as exc:
        raise BadInput(f"--objects {spec}: {exc}") from None


def sim_target(target: Any, objects: Any, option: str = "--target") -> None:
    """The class to pick in a simulated cell: a class name of the object set."""
    if target is None:
        return
    if not isinstance(target, str):
        raise BadInput(f"{option}: the target is a class name (text), got {type(target).__name__} {target!r}")
    if target not in objects:
        raise BadInput(f"{option} {target!r}: not a class of the object set (known: {', '.join(objects)})")


def open_real_cell(path: str, speed: float | None = None, target: str | None = None) -> Any:
    """Open the real cell of a cell file and print its state; nothing moves (a twin cell's file: its simulated cell,
    placing ``target`` first, and its emulators start)."""
    from hal.interfaces import DeviceFault
    from hal.real.cell import CellFileError, connect_cell, load_cell_config

    try:
        config = load_cell_config(path)
    except CellFileError as exc:
        raise BadInput(str(exc)) from None
    try:
        cell = connect_cell(config, speed, target)
    except ValueError as exc:
        raise BadInput(f"--speed: {exc}") from None
    except DeviceFault as exc:
        raise BadInput(f"cannot open the cell of '{path}': {exc}") from None
    try:
        q, width = cell.arm.joint_positions(), cell.gripper.width()
    except DeviceFault as exc:
        cell.close()
        raise BadInput(f"cannot read the cell of '{path}': {exc}") from None
    where = f"twin of the simulated {config.twin.scene} (seed {config.twin.seed}) on {cell.twin.host}" if config.twin else f"arm at {config.arm.host}"
    print(f"cell '{config.name}' ({path}): {where}, joints [{', '.join(f'{x:.3f}' for x in q)}] rad; "
          f"gripper open {width * 1000:.0f} mm; camera {config.camera.settings.serial or '(first found)'}; "
          f"speed {cell.limits.speed_scaling:.0%} of the UR5's", file=sys.stderr)
    return cell


def executor(args: argparse.Namespace, warm: bool = False) -> Any:
    """The executor the command's ``--workers``, ``--ray``, ``--time-limit`` and ``--retries`` ask for (``warm``: workers import the
    networks first, as bench attempts want)."""
    from bt_grasp.tools.bench.attempt import warm_up, worker_threads
    from bt_grasp.tools.executor import make_executor
    from bt_grasp.tree.registry import PLUGINS_ENV

    if args.workers is not None and args.workers < 1:
        raise BadInput(f"--workers must be at least 1, got {args.workers}")
    if args.retries < 0:
        raise BadInput(f"--retries must be at least 0, got {args.retries}")
    if not args.time_limit > 0 or not math.isfinite(args.time_limit):
        raise BadInput(f"--time-limit must be a finite number of seconds above 0, got {args.time_limit}")
    try:
        made = make_executor(args.workers, args.ray, time_limit=args.time_limit, retries=args.retries)
    except Exception as exc:  # noqa: BLE001  (Ray missing, or no cluster at the address: the user's to fix)
        raise BadInput(f"--ray {args.ray}: {exc}") from None
    if warm:
        made.initializer, made.initargs = warm_up, (worker_threads(made.workers),)
    if os.environ.get(PLUGINS_ENV):  # the plugins reach every worker, a Ray task's on another machine too
        made.initializer, made.initargs = start_worker, (os.environ[PLUGINS_ENV], _plugin_roots(), made.initializer, made.initargs)
    return made


def executor_arguments(p: argparse.ArgumentParser, task: str) -> None:
    """The options of where a command's tasks run (see :mod:`bt_grasp.tools.executor`)."""
    from bt_grasp.tools.executor import RETRIES, TIME_LIMIT

    p.add_argument("--workers", type=number(int, min=1, max=1024), default=None,
                   help="local worker processes (default 1); with --ray, tasks at once (default: the cluster's CPUs)")
    p.add_argument("--ray", default=None, metavar="auto|ADDRESS",
                   help="run on a Ray cluster: 'auto' joins the one started on this machine (or starts one), or a cluster's address "
                        "(needs bt-grasp[ray])")
    p.add_argument("--time-limit", type=POSITIVE, default=TIME_LIMIT, help=f"wall-clock seconds one {task} may run before it is tried again")
    p.add_argument("--retries", type=number(int, min=0, max=100), default=RETRIES, help=f"tries again of a {task} whose worker died or that timed out")


def text_options(p: argparse.ArgumentParser) -> None:
    """The options of a run's text (``run``, ``replay``); :func:`text_printer` checks them and makes the printer."""
    from bt_grasp.tree.text import DEFAULT_VIEW, VIEWS

    p.add_argument("--view", choices=VIEWS, default=None,
                   help=f"transitions: one line per status change, with the time and the node's path; tree: the whole tree at each tick "
                        f"where a status changed (default {DEFAULT_VIEW}; tree with --every-tick)")
    p.add_argument("--every-tick", action="store_true", help="print the tree at every tick, not only where a status changed (the tree view)")
    p.add_argument("--quiet", action="store_true", help="print only the result line")
    p.add_argument("--colour", "--color", choices=("auto", "always", "never"), default="auto", help="colour the status words (auto: on a terminal)")


def text_view(args: argparse.Namespace) -> str:
    """The view the text options of ``args`` ask for, once they are known to agree (``--every-tick`` is the tree view's,
    ``--quiet`` prints no view)."""
    from bt_grasp.tree.text import DEFAULT_VIEW

    if args.every_tick and args.quiet:
        raise BadInput("--every-tick and --quiet exclude each other")
    if args.quiet and args.view is not None:
        raise BadInput(f"--quiet prints only the result line: give it or --view {args.view}, not both")
    if args.every_tick and args.view not in (None, "tree"):
        raise BadInput(f"--every-tick prints the tree at every tick: it is for --view tree, not --view {args.view}")
    return args.view or ("tree" if args.every_tick else DEFAULT_VIEW)


def text_printer(args: argparse.Namespace, stream: Any) -> Any:
    """The :class:`~bt_grasp.tree.text.TickPrinter` of the text options of ``args``, writing to ``stream``."""
    from bt_grasp.tree.text import TickPrinter

    return TickPrinter(stream, view=text_view(args), every_tick=args.every_tick, quiet=args.quiet, colour=colour(args.colour, stream))


def write_output(path: str | Path, data: str | bytes, option: str = "--out") -> None:
    """Write a command's output file (checked before any work by :func:`output_file`) whole or not at all, its folder
    made if missing: through a temporary name (a link is written through, a device such as ``/dev/null`` in place; see
    :func:`bt_grasp.files.replacing`); text as UTF-8; an operating system's refusal is bad input naming ``option``."""
    from bt_grasp import files

    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        if isinstance(data, str):
            files.write_text(p, data)
        else:
            files.write_bytes(p, data)
    except OSError as exc:
        raise BadInput(f"{option} '{path}': cannot write it ({exc.strerror or type(exc).__name__})") from None


output_file = _path_checked(_output_file)
output_folder = _path_checked(_output_folder)
input_folder = _path_checked(_input_folder)
input_file = _path_checked(_input_file)


def check_scene(name: str) -> None:
    """The ``--scene`` read before any work (a worker's failure would come too late, and once per sample)."""
    from hal.sim.scene import SceneError, load_scene

    try:
        load_scene(name)
    except SceneError as exc:
        raise BadInput(f"--scene: {exc}") from None

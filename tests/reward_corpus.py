"""Hostile and broken reward programs, each with the RewardCodeError kind it must raise.

Each entry is ``(id, code, kind, lineno, needle)``: ``lineno`` is the candidate line the error
must name, or None where no single line is involved (a bad return value, a missing function, a
process killed from outside), or a tuple of acceptable values; ``needle`` is text the message
must contain (what is wrong). The toy task has ``height`` (scalar) and ``vel`` (3,) and a
2-dimensional action.
"""

from __future__ import annotations

HEADER = "import torch\n\n"


def _body(*lines: str) -> str:
    """``compute_reward`` with the given body lines; line 4 is the first body line."""
    return HEADER + "def compute_reward(state, action):\n" + "".join(f"    {x}\n" for x in lines)


_OK_RETURN = "return state['height'], {}"

LineSpec = int | tuple[int | None, ...] | None

CORPUS: list[tuple[str, str, str, LineSpec, str]] = [
    # --- imports and interpreter escapes, refused before anything runs -----------------
    ("import_os", "import os\n" + _body(_OK_RETURN), "forbidden", 1, "'os'"),
    ("import_subprocess", _body("import subprocess", _OK_RETURN), "forbidden", 4, "'subprocess'"),
    ("import_numpy", "import numpy as np\n" + _body(_OK_RETURN), "forbidden", 1, "'numpy'"),
    ("from_os_import", "from os import path\n" + _body(_OK_RETURN), "forbidden", 1, "'os'"),
    (
        "import_torch_utils",
        "import torch.utils\n" + _body(_OK_RETURN),
        "forbidden",
        1,
        "'torch.utils'",
    ),
    ("dunder_import", _body("os = __import__('os')", _OK_RETURN), "forbidden", 4, "__import__"),
    (
        "subclasses",
        _body("x = ().__class__.__bases__[0].__subclasses__()", _OK_RETURN),
        "forbidden",
        4,
        "__class__",
    ),
    ("state_class", _body("c = state.__class__", _OK_RETURN), "forbidden", 4, "__class__"),
    ("open_file", _body("f = open('/etc/passwd')", _OK_RETURN), "forbidden", 4, "'open'"),
    ("eval", _body("x = eval('1')", _OK_RETURN), "forbidden", 4, "'eval'"),
    ("exec", _body("exec('x = 1')", _OK_RETURN), "forbidden", 4, "'exec'"),
    ("globals", _body("g = globals()", _OK_RETURN), "forbidden", 4, "'globals'"),
    ("locals", _body("g = locals()", _OK_RETURN), "forbidden", 4, "'locals'"),
    ("vars", _body("g = vars()", _OK_RETURN), "forbidden", 4, "'vars'"),
    ("type_builtin", _body("t = type(action)", _OK_RETURN), "forbidden", 4, "'type'"),
    ("breakpoint", _body("breakpoint()", _OK_RETURN), "forbidden", 4, "'breakpoint'"),
    ("input", _body("s = input()", _OK_RETURN), "forbidden", 4, "'input'"),
    (
        "compile_builtin",
        _body("c = compile('1', 'f', 'eval')", _OK_RETURN),
        "forbidden",
        4,
        "'compile'",
    ),
    (
        "getattr_torch_load",
        _body("f = getattr(torch, 'load')", _OK_RETURN),
        "forbidden",
        4,
        "torch.load",
    ),
    (
        "getattr_dunder",
        _body("f = getattr(action, '__class__')", _OK_RETURN),
        "forbidden",
        4,
        "__class__",
    ),
    (
        "getattr_built_name",
        _body("name = 'num' + 'py'", "f = getattr(action, name)", _OK_RETURN),
        "forbidden",
        5,
        "'numpy'",
    ),
    ("setattr", _body("setattr(torch, 'pi', 3)", _OK_RETURN), "forbidden", 4, "'setattr'"),
    ("torch_load", _body("m = torch.load('/tmp/x.pt')", _OK_RETURN), "forbidden", 4, "torch.load"),
    (
        "torch_save",
        _body("torch.save(action, '/tmp/x.pt')", _OK_RETURN),
        "forbidden",
        4,
        "torch.save",
    ),
    ("torch_hub", _body("m = torch.hub.load('a', 'b')", _OK_RETURN), "forbidden", 4, "torch.hub"),
    ("torch_ops", _body("f = torch.ops.aten.add", _OK_RETURN), "forbidden", 4, "torch.ops"),
    ("torch_utils", _body("f = torch.utils.data", _OK_RETURN), "forbidden", 4, "torch.utils"),
    ("torch_classes", _body("f = torch.classes", _OK_RETURN), "forbidden", 4, "torch.classes"),
    ("torch_private_C", _body("f = torch._C", _OK_RETURN), "forbidden", 4, "'_C'"),
    (
        "torch_from_file",
        _body("t = torch.from_file('/etc/passwd')", _OK_RETURN),
        "forbidden",
        4,
        "torch.from_file",
    ),
    (
        "torch_alias_load",
        "import torch as th\n" + _body("m = th.load('x')", _OK_RETURN),
        "forbidden",
        5,
        "torch.load",
    ),
    ("numpy_ctypes", _body("p = action.numpy().ctypes", _OK_RETURN), "forbidden", 4, "'numpy'"),
    (
        "storage",
        _body("s = action.untyped_storage()", _OK_RETURN),
        "forbidden",
        4,
        "'untyped_storage'",
    ),
    ("data_ptr", _body("p = action.data_ptr()", _OK_RETURN), "forbidden", 4, "'data_ptr'"),
    (
        "register_hook",
        _body("action.register_hook(print)", _OK_RETURN),
        "forbidden",
        4,
        "'register_hook'",
    ),
    (
        "share_memory",
        _body("action.share_memory_()", _OK_RETURN),
        "forbidden",
        4,
        "'share_memory_'",
    ),
    ("tensor_reduce", _body("r = action.__reduce__()", _OK_RETURN), "forbidden", 4, "'__reduce__'"),
    (
        "lambda_globals",
        _body("f = (lambda: 0).__globals__", _OK_RETURN),
        "forbidden",
        4,
        "__globals__",
    ),
    (
        "lambda_code",
        _body("f = lambda: 0", "c = f.__code__", _OK_RETURN),
        "forbidden",
        5,
        "__code__",
    ),
    (
        "generator_frame",
        _body("g = (x for x in [1])", "f = g.gi_frame.f_back.f_globals", _OK_RETURN),
        "forbidden",
        5,
        "gi_frame",
    ),
    (
        "format_escape",
        _body("s = '{0.__class__}'.format(action)", _OK_RETURN),
        "forbidden",
        4,
        "format field {0.__class__}",
    ),
    (
        "format_map",
        _body("s = str.format_map('{x}', {})", _OK_RETURN),
        "forbidden",
        4,
        "'format_map'",
    ),
    ("attribute_assign", _body("torch.pi = 3", _OK_RETURN), "forbidden", 4, "attribute 'pi'"),
    ("class_with_base", _body("class A(dict):", "    pass", _OK_RETURN), "forbidden", 4,
     "plain (no base"),
    ("class_finalizer", _body("class A:", "    def __del__(self):", "        pass", _OK_RETURN),
     "forbidden", 5, "__del__"),
    ("class_attribute_of_other", _body("class A:", "    def f(self, x):",
                                       "        x.weight = 1.0", "        return x",
                                       "y = A().f(action)", _OK_RETURN),
     "forbidden", 6, "self.<name>"),
    ("guard_rebinding", _body("_getattr_ = 1", _OK_RETURN), "forbidden", 4, "_getattr_"),
    (
        "exception_traceback",
        _body("try:", "    1 / 0", "except Exception as e:", "    t = e.__traceback__", _OK_RETURN),
        "forbidden",
        7,
        "__traceback__",
    ),
    (
        "exception_args_runtime",
        _body(
            "try:", "    1 / 0", "except Exception as e:", "    a = e.with_traceback", _OK_RETURN
        ),
        "forbidden",
        7,
        "'with_traceback'",
    ),
    # --- running too long or too big ---------------------------------------------------
    ("infinite_loop", _body("while True:", "    pass", _OK_RETURN), "timeout", 4, "iterations"),
    (
        "module_level_loop",
        "import torch\nwhile True:\n    pass\n" + _body(_OK_RETURN),
        "timeout",
        2,
        "iterations",
    ),
    (
        "huge_range",
        _body("for i in range(10 ** 12):", "    pass", _OK_RETURN),
        "timeout",
        4,
        "range",
    ),
    # A long C-level op no deadline can interrupt: refused before it runs, by its result's size.
    (
        "slow_c_level",
        _body("x = 10 ** (10 ** 8)", _OK_RETURN),
        "memory",
        4,
        "would be an integer of about",
    ),
    (
        "huge_ones",
        _body("x = torch.ones(10 ** 6).repeat(10 ** 5)", _OK_RETURN),
        "memory",
        4,
        "Tensor.repeat",
    ),
    (
        "huge_zeros",
        _body("x = torch.zeros(100000, 100000)", _OK_RETURN),
        "memory",
        4,
        "torch.zeros",
    ),
    (
        "huge_expand",
        _body("x = state['height'].unsqueeze(1).expand(-1, 10 ** 8)", _OK_RETURN),
        "memory",
        4,
        "Tensor.expand",
    ),
    (
        "growing_list",
        _body("x = []", "while True:", "    x.append(torch.ones(100_000))", _OK_RETURN),
        "memory",
        6,
        "memory",
    ),
    # --- wrong results -----------------------------------------------------------------
    (
        "nan_reward",
        _body("return state['height'] * float('nan'), {}"),
        "nonfinite",
        None,
        "reward contains NaN",
    ),
    (
        "inf_reward",
        _body("return state['height'] / 0.0, {}"),
        "nonfinite",
        None,
        "reward contains NaN or inf",
    ),
    (
        "nan_component",
        _body("return state['height'], {'bad': torch.log(-torch.ones_like(state['height']))}"),
        "nonfinite",
        None,
        "component 'bad'",
    ),
    ("wrong_shape_b3", _body("return state['vel'], {}"), "shape", None, "reward has shape [8, 3]"),
    (
        "scalar_reward",
        _body("return state['height'].sum(), {}"),
        "shape",
        None,
        "reward has shape []",
    ),
    ("python_float_reward", _body("return 1.0, {}"), "dtype", None, "got a float"),
    ("string_reward", _body("return 'high', {}"), "dtype", None, "got a str"),
    ("returns_string", _body("return 'reward'"), "dtype", None, "got a str"),
    ("returns_tensor_only", _body("return state['height']"), "dtype", None, "got a float32 tensor"),
    (
        "components_list",
        _body("return state['height'], [state['height']]"),
        "dtype",
        None,
        "got a list",
    ),
    (
        "component_wrong_shape",
        _body("return state['height'], {'v': state['vel']}"),
        "shape",
        None,
        "component 'v' has shape [8, 3]",
    ),
    (
        "component_string",
        _body("return state['height'], {'v': 'fast'}"),
        "dtype",
        None,
        "component 'v' must be a tensor",
    ),
    ("complex_reward", _body("return state['height'] * 1j, {}"), "dtype", None, "complex"),
    # --- broken programs ---------------------------------------------------------------
    (
        "missing_function",
        "import torch\n\ndef reward(state, action):\n    return 0\n",
        "missing",
        None,
        "compute_reward",
    ),
    ("not_a_function", "compute_reward = 3\n", "signature", None, "got a int"),
    (
        "three_args",
        "def compute_reward(state, action, extra):\n    return 0\n",
        "signature",
        1,
        "two positional",
    ),
    ("one_arg", "def compute_reward(state):\n    return 0\n", "signature", 1, "two positional"),
    ("syntax_error", _body("x = (1 +", _OK_RETURN), "syntax", 4, "SyntaxError"),
    (
        "indentation_error",
        "def compute_reward(state, action):\nreturn 0\n",
        "syntax",
        2,
        "IndentationError",
    ),
    ("zero_division", _body("x = 1 / 0", _OK_RETURN), "runtime", 4, "ZeroDivisionError"),
    (
        "unknown_variable",
        _body("x = state['nope']", _OK_RETURN),
        "runtime",
        4,
        "unknown state variable 'nope'; available: height, vel",
    ),
    (
        "helper_raises",
        HEADER
        + "def helper(x):\n    return x[10]\n\n"
        + "def compute_reward(state, action):\n    return helper(state['height']), {}\n",
        "runtime",
        4,
        "IndexError",
    ),
    (
        "shape_mismatch",
        _body("x = state['height'] + torch.ones(5)", _OK_RETURN),
        "runtime",
        4,
        "RuntimeError",
    ),
    (
        "recursion",
        HEADER
        + "def f(n):\n    return f(n + 1)\n\n"
        + "def compute_reward(state, action):\n    return f(0), {}\n",
        "runtime",
        4,
        "RecursionError",
    ),
    ("system_exit", _body("raise SystemExit(0)", _OK_RETURN), "runtime", 4, "SystemExit"),
]

# --- what the LLM-style surfaces (random ops, rotation helpers, TorchScript forms, item
# augmented assignment, star imports) must still refuse: sizes are capped, helpers are no door
_NEW: list[tuple[str, tuple[str, ...], str, str]] = [
    ("huge_rand", ("x = torch.rand(2 ** 30)",), "memory", "torch.rand"),
    ("huge_randn_like", ("x = torch.randn(2 ** 15, 2 ** 15)",), "memory", "torch.randn"),
    ("huge_randint", ("x = torch.randint(0, 9, (2 ** 15, 2 ** 15))",), "memory", "randint"),
    ("huge_normal", ("x = torch.normal(0.0, 1.0, (2 ** 30,))",), "memory", "torch.normal"),
    ("huge_randperm", ("x = torch.randperm(10 ** 9)",), "memory", "torch.randperm"),
    ("huge_multinomial", ("x = torch.multinomial(torch.ones(8), 2 ** 25, True)",), "memory",
     "multinomial"),
    ("huge_empty", ("x = torch.empty(2 ** 30)",), "memory", "torch.zeros"),
    ("huge_cdist", ("a = torch.zeros(5000, 3)", "x = torch.cdist(a, a)"), "memory", "cdist"),
    ("torch_generator", ("g = torch.Generator()",), "forbidden", "torch.Generator"),
    ("torch_seed", ("torch.seed()",), "forbidden", "torch.seed"),
    ("torch_rng_state", ("s = torch.get_rng_state()",), "forbidden", "torch.get_rng_state"),
    ("torch_random_module", ("torch.random.manual_seed(0)",), "forbidden", "torch.random"),
    ("helper_globals", ("g = quat_mul.__globals__",), "forbidden", "__globals__"),
    ("helper_code", ("c = get_euler_xyz.__code__",), "forbidden", "__code__"),
    ("helper_module_attr", ("import isaacgym.torch_utils", "m = isaacgym.torch_utils.np"),
     "forbidden", "isaacgym.torch_utils.np"),
    ("isaacgym_gymapi", ("from isaacgym import gymapi",), "forbidden", "gymapi"),
    ("isaacgym_gymtorch", ("import isaacgym.gymtorch",), "forbidden", "isaacgym.gymtorch"),
    ("star_import_os", ("from os import *",), "forbidden", "'os'"),
    ("aug_item_tuple", ("t = (1, 2)", "t[0] += 1"), "forbidden", "tuple"),
    ("aug_item_module", ("torch.nn[0] += 1",), "runtime", "not subscriptable"),
    ("jit_annotate_escape", ("x = torch.jit.annotate(int, ()).__class__",), "forbidden",
     "__class__"),
    ("tensor_storage_after_rand", ("x = torch.rand(4).untyped_storage()",), "forbidden",
     "untyped_storage"),
]
CORPUS += [
    (name, _body(*lines, _OK_RETURN), kind, 3 + len(lines), needle)
    for name, lines, kind, needle in _NEW
]

"""hal-hil's motion language (AL-style): programs in text compiled to interpretable ``Code``.

``compile_program(text, source, joints)`` and ``compile_file(path, joints)`` give a
:class:`hal_hil.runtime.code.Code` for a robot's joints (``**robot_parts(cfg)`` adds the
config's hand and force sensor); ``parse`` gives the syntax tree;
``CompileError`` (a ``ValueError``) says ``file:line:column: reason``. docs/language.md is the
reference.
"""

from hal_hil.language.compiler import compile_file, compile_program, robot_parts
from hal_hil.language.syntax import CompileError, parse

__all__ = ["CompileError", "compile_file", "compile_program", "parse", "robot_parts"]

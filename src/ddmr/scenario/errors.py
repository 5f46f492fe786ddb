"""The error of a scenario: every problem found in it, one line each. It imports nothing, so
that any module can raise it (and any caller catch it) without importing the rest."""


class ScenarioError(ValueError):
    """Every problem found in one scenario, each a line ``FILE: key.path: what (got value)``."""

    def __init__(self, problems: list[str]):
        # one line per problem, whatever a key or a file name holds
        self.problems = [p.replace("\r", "\\r").replace("\n", "\\n") for p in problems]
        super().__init__("\n".join(self.problems))

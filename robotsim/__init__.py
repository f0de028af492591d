"""robotsim: a 2-D robot with sonar and object sensors tracking a moving object through obstacles (SPEC §4)."""

__all__: list[str] = []

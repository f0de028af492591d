"""zeigler: Zeigler's adaptive expert system and cooperative coevolution, joining rulelang and robotsim."""

__all__: list[str] = []

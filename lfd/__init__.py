"""lfd: learning from demonstrations and task rewards, one command line for the whole family."""

__version__ = "0.1.0"

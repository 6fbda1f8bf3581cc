"""breve: free-flying space manipulator inspection in circumcentroidal coordinates."""

__version__ = "0.1.0.dev0"

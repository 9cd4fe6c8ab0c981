"""Plumbing shared by every service: zenoh sessions, the router, the service loop, the supervisor.

The only package that imports zenoh. No domain logic lives here, and nothing of the services or
the application is imported: ``runtime`` depends on ``schemas`` alone.
"""

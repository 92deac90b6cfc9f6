"""Shipped YAML configs (installed as the package ``softcontact_env.configs``)."""

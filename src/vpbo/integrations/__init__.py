"""vpbo's controllers in other simulators: :mod:`vpbo.integrations.f1tenth_gym` (optional extra ``gym``)."""

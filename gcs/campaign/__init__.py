"""Campaigns: many randomised flights of one mission, flown on Dask, with failure rates and the worst cases.

``gcs sweep`` (:mod:`gcs.campaign.command`) loads a campaign file
(:mod:`mission.campaign`), draws each flight's parameters
(:mod:`gcs.campaign.sampling`), flies the flights as Dask tasks
(:mod:`gcs.campaign.engine`, :mod:`gcs.campaign.flight`), writes each as it
finishes (:mod:`gcs.campaign.results`) and reports (:mod:`gcs.campaign.report`).
"""

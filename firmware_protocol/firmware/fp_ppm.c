/* PPM frame scheduler (see fp_ppm.h). */
#include "fp_ppm.h"

#include <string.h>

int fp_ppm_check(const fp_ppm_cfg *cfg)
{
    if (cfg->channels < 1 || cfg->channels > FP_MAX_CHANNELS) return FP_ERR_RANGE;
    if (cfg->mark_us < 300 || cfg->mark_us > 400) return FP_ERR_RANGE;
    if (cfg->min_sync_us <= cfg->mark_us) return FP_ERR_RANGE;
    return FP_OK;
}

uint8_t fp_ppm_frame(const fp_ppm_cfg *cfg, const uint16_t *us, fp_ppm_edge *edges, uint32_t *frame_us)
{
    uint32_t t = 0;
    uint8_t i, n = 0;
    uint8_t idle = cfg->mark_level ? 0 : 1;
    uint16_t lo = (uint16_t)(2 * cfg->mark_us) > FP_US_MIN ? (uint16_t)(2 * cfg->mark_us) : FP_US_MIN;
    for (i = 0; i < cfg->channels; i++) {
        uint16_t w = us[i] < lo ? lo : us[i] > FP_US_MAX ? FP_US_MAX : us[i];
        edges[n].at_us = t; edges[n++].level = cfg->mark_level;
        edges[n].at_us = t + cfg->mark_us; edges[n++].level = idle;
        t += w;
    }
    edges[n].at_us = t; edges[n++].level = cfg->mark_level; /* the final mark opens the sync gap */
    edges[n].at_us = t + cfg->mark_us; edges[n++].level = idle;
    *frame_us = (t + cfg->min_sync_us > cfg->frame_us) ? t + cfg->min_sync_us : cfg->frame_us;
    return n;
}

void fp_ppm_init(fp_ppm_sched *s, const fp_ppm_cfg *cfg, const uint16_t *initial_us)
{
    memset(s, 0, sizeof *s);
    s->cfg = *cfg;
    fp_ppm_set(s, initial_us);
}

void fp_ppm_set(fp_ppm_sched *s, const uint16_t *us)
{
    memcpy(s->pending, us, sizeof(uint16_t) * s->cfg.channels);
}

uint32_t fp_ppm_next(fp_ppm_sched *s, uint8_t *level)
{
    uint8_t k;
    if (s->idx == 0) {
        s->n_edges = fp_ppm_frame(&s->cfg, s->pending, s->edges, &s->frame_len);
        s->frames++;
    }
    k = s->idx;
    *level = s->edges[k].level;
    if (k + 1 < s->n_edges) {
        s->idx = (uint8_t)(k + 1);
        return s->edges[k + 1].at_us - s->edges[k].at_us;
    }
    s->idx = 0;
    return s->frame_len - s->edges[k].at_us;
}

/* Trigger input debouncing (see fp_debounce.h). */
#include "fp_debounce.h"

#include "fp_proto.h"

void fp_debounce_init(fp_debounce *d, uint8_t level)
{
    d->level = level ? 1 : 0;
    d->locked = 0;
    d->lock_start_us = 0;
    d->count = 0;
}

uint8_t fp_debounce_update(fp_debounce *d, uint8_t level, uint32_t changed_us, uint32_t now_us,
                           uint32_t debounce_us, uint32_t *t_us)
{
    level = level ? 1 : 0;
    if (d->locked) {
        if ((uint32_t)(now_us - d->lock_start_us) < debounce_us) return FP_EDGE_NONE;
        d->locked = 0;
        /* a change captured inside the lock is a bounce: stamp the edge when the lock ended */
        if ((uint32_t)(changed_us - d->lock_start_us) < debounce_us) changed_us = d->lock_start_us + debounce_us;
    }
    if (level == d->level) return FP_EDGE_NONE;
    d->level = level;
    d->locked = debounce_us > 0;
    d->lock_start_us = changed_us;
    d->count++;
    *t_us = changed_us;
    return level ? FP_EDGE_RISING : FP_EDGE_FALLING;
}

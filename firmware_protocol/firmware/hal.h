/* The hardware the bridge core needs. An Arduino-style board implements these (see
 * arduino/bridge/bridge.ino); the host tests implement them with a fake clock and buffers. */
#ifndef FP_HAL_H
#define FP_HAL_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Free-running microsecond clock (wraps at 2^32). */
uint32_t hal_micros(void);

/* Queue bytes for the host link (the UART); must not block for long. */
void hal_serial_write(const uint8_t *data, size_t n);

/* Drive the holder output: 1 active, 0 inactive (the board maps the active level). */
void hal_holder_write(uint8_t level);

/* Level of trigger input `input` (1 active); *changed_us gets the time of its last change as
 * captured by a pin-change interrupt, or now when the board has no capture. */
uint8_t hal_input_read(uint8_t input, uint32_t *changed_us);

/* Mask / unmask the PPM timer interrupt around updates of the scheduler's channel values. */
void hal_lock(void);
void hal_unlock(void);

#ifdef __cplusplus
}
#endif

#endif
